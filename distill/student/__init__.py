"""DWARF, the scene-flow student (docs/student.md): ``build_student(variant)`` and the unit converters."""

from distill.student.backend import BACKENDS
from distill.student.config import DwarfConfig
from distill.student.model import DWARF
from distill.student.units import from_model_units, resize_bilinear_tf1, to_model_units
from distill.student.variants import VARIANTS, build_student, variant_config

__all__ = [
    "BACKENDS",
    "DWARF",
    "VARIANTS",
    "DwarfConfig",
    "build_student",
    "from_model_units",
    "resize_bilinear_tf1",
    "to_model_units",
    "variant_config",
]
