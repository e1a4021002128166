"""KITTI ground truth as Labels (the contract of ``distill generate --teacher gt``).

d1 = disp_occ_0, d2 = disp_occ_1, flow = flow_occ, valid = their occ masks; extras ``noc_d1``,
``noc_d2``, ``noc_flow`` (bool masks of the noc folders) and ``obj_map`` (uint8) where present.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from distill.labels.errors import DataError
from distill.labels.kitti_png import read_disp_png, read_flow_png, read_obj_map
from distill.labels.schema import Labels

# The GT folders of KITTI 2015's data_scene_flow/training, by the component they hold (docs/discovery.md).
OCC_FOLDERS = {"d1": "disp_occ_0", "d2": "disp_occ_1", "flow": "flow_occ"}
NOC_FOLDERS = {"d1": "disp_noc_0", "d2": "disp_noc_1", "flow": "flow_noc"}
OBJ_MAP = "obj_map"  # optional: no public copy of the training split has it
GT_FOLDERS = (*(f for c in OCC_FOLDERS for f in (OCC_FOLDERS[c], NOC_FOLDERS[c])), OBJ_MAP)


def read_gt_labels(gt: Mapping[str, str | Path]) -> Labels:
    """Read the GT files of one sample (folder name → file). DataError if no occ component exists."""
    values, valid, extras = {}, {}, {}
    for comp, folder in OCC_FOLDERS.items():
        if folder in gt:
            reader = read_flow_png if comp == "flow" else read_disp_png
            values[comp], valid[comp] = reader(gt[folder])
    for comp, folder in NOC_FOLDERS.items():
        if folder in gt:
            reader = read_flow_png if comp == "flow" else read_disp_png
            extras[f"noc_{comp}"] = reader(gt[folder])[1]
    if OBJ_MAP in gt:
        extras[OBJ_MAP] = read_obj_map(gt[OBJ_MAP])
    if not values:
        where = next(iter(gt.values()), "sample")
        raise DataError(Path(where), f"no GT occ folder ({', '.join(OCC_FOLDERS.values())}) for this sample")
    return Labels(**values, valid=valid, extras=extras).validate("gt")
