"""``gt``: KITTI 2015's ground truth as a label source (``distill generate --teacher gt``), a FileSource.

Reads each sample's GT PNGs (distill.labels.gt: d1 = disp_occ_0, d2 = disp_occ_1, flow = flow_occ, their occ masks
as validity, the noc masks and obj_map as extras; no confidence: ``Labels.confidence_of`` reads it as
1 where valid). Only the training split's pair 10 → 11 has them on real
KITTI; the dense GT of a synthetic tree's multiview pairs is scored by ``distill manifest quality`` instead.
"""

from __future__ import annotations

from collections.abc import Mapping

from distill.labels.gt import read_gt_labels
from distill.labels.schema import Labels
from distill.teachers.base import TeacherInfo, check_device


class KittiGTSource:
    """The GT files of a sample as Labels. Weight-free, knob-free, CPU only."""

    name = "gt"
    version = "kitti-png-1"
    components = ("d1", "d2", "flow")
    splits = ("training",)

    def __init__(self, device: str = "cpu") -> None:
        check_device(device)
        self.device = "cpu"  # decoding PNGs: nothing to place on a GPU

    @classmethod
    def describe(cls) -> TeacherInfo:
        """What ``distill teachers list`` shows."""
        return cls().info()

    def info(self) -> TeacherInfo:
        return TeacherInfo(self.name, self.version, self.components, ("valid", "noc_d1/d2/flow", "obj_map"), 0,
                           True, True, None, self.device)

    def config_hash(self) -> str:
        return ""  # no knobs; "" is what the run key of every GT label set holds

    def to(self, device: str) -> KittiGTSource:
        check_device(device)
        return self

    def read_files(self, files: Mapping[str, str]) -> Labels:
        """Folder name → GT file of one sample; DataError when none of the occ folders is there."""
        return read_gt_labels(files)
