"""KITTI ground truth as Labels (the contract of ``distill generate --teacher gt``).

d1 = disp_occ_0, d2 = disp_occ_1, flow = flow_occ, valid = their occ masks; extras ``noc_d1``,
``noc_d2``, ``noc_flow`` (bool masks of the noc folders) and ``obj_map`` (uint8) where present.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from manifests.errors import DataError
from manifests.kitti_png import read_disp_png, read_flow_png, read_obj_map
from manifests.labels import Labels

_OCC = {"d1": "disp_occ_0", "d2": "disp_occ_1", "flow": "flow_occ"}
_NOC = {"d1": "disp_noc_0", "d2": "disp_noc_1", "flow": "flow_noc"}


def read_gt_labels(gt: Mapping[str, str | Path]) -> Labels:
    """Read the GT files of one sample (folder name → file). DataError if no occ component exists."""
    values, valid, extras = {}, {}, {}
    for comp, folder in _OCC.items():
        if folder in gt:
            reader = read_flow_png if comp == "flow" else read_disp_png
            values[comp], valid[comp] = reader(gt[folder])
    for comp, folder in _NOC.items():
        if folder in gt:
            reader = read_flow_png if comp == "flow" else read_disp_png
            extras[f"noc_{comp}"] = reader(gt[folder])[1]
    if "obj_map" in gt:
        extras["obj_map"] = read_obj_map(gt["obj_map"])
    if not values:
        where = next(iter(gt.values()), "sample")
        raise DataError(Path(where), "no GT occ folder (disp_occ_0, disp_occ_1, flow_occ) for this sample")
    return Labels(**values, valid=valid, extras=extras).validate("gt")
