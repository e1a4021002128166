"""DWARF, the scene-flow student (docs/student.md): ``build_student(variant)`` and the unit converters."""

from students.dwarf.model import DWARF, from_model_units, resize_bilinear_tf1, to_model_units
from students.dwarf.variants import VARIANTS, DwarfConfig, build_student, variant_config

__all__ = [
    "DWARF",
    "VARIANTS",
    "DwarfConfig",
    "build_student",
    "from_model_units",
    "resize_bilinear_tf1",
    "to_model_units",
    "variant_config",
]
