"""The data contract (bottom layer): label schema, codecs, shards and manifests. numpy/h5py/pyarrow only."""

from typing import TYPE_CHECKING

from distill.labels.calib import Calib, read_calib_cam_to_cam
from distill.labels.errors import DataError
from distill.labels.flo import read_flo, write_flo
from distill.labels.kitti_png import (
    read_disp_png,
    read_flow_png,
    read_image,
    read_obj_map,
    write_disp_png,
    write_flow_png,
    write_image,
    write_obj_map,
)
from distill.labels.pfm import read_pfm, write_pfm
from distill.labels.schema import COMPONENTS, LabelError, Labels

if TYPE_CHECKING:
    from distill.labels.store import LabelStore

# Imported on first use: LabelStore pulls in h5py and pyarrow, which the codecs alone never need.
_LAZY = {"LabelStore": "distill.labels.store"}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'manifests' has no attribute {name!r}")

__all__ = [
    "COMPONENTS",
    "Calib",
    "DataError",
    "LabelError",
    "LabelStore",
    "Labels",
    "read_calib_cam_to_cam",
    "read_disp_png",
    "read_flo",
    "read_flow_png",
    "read_image",
    "read_obj_map",
    "read_pfm",
    "write_disp_png",
    "write_flo",
    "write_flow_png",
    "write_image",
    "write_obj_map",
    "write_pfm",
]
