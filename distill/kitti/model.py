"""What discovery returns: one Sample per image pair, and a Discovery of every split under a root."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from distill.labels.gt import GT_FOLDERS, OBJ_MAP

REQUIRED_GT = tuple(f for f in GT_FOLDERS if f != OBJ_MAP)
# The split names (docs/design.md, Splits), in display order.
SPLITS = ("training", "testing", "multiview", "multiview-testing")
GT_PAIR = 10  # the benchmark pair 10 -> 11
MULTIVIEW_FRAMES = 21  # frames 00..20, pairs 00->01 .. 19->20


def sample_id(split: str, seq: int, t: int) -> str:
    """``kitti15/<split>/<seq:06d>_<t:02d>``: the pair t -> t+1 of sequence seq."""
    return f"kitti15/{split}/{seq:06d}_{t:02d}"


@dataclass(frozen=True)
class Sample:
    """One pair t -> t+1: four image paths, GT files by folder name, calibration and what is wrong.

    ``size`` is (W, H) of l1 from its PNG header (None when l1 is unreadable); ``problems`` is empty
    for a usable sample. Paths are absolute.
    """

    sample_id: str
    split: str
    seq: int
    t: int
    l1: Path
    r1: Path
    l2: Path
    r2: Path
    gt: Mapping[str, Path] = field(default_factory=dict)
    calib: Path | None = None
    size: tuple[int, int] | None = None
    problems: tuple[str, ...] = ()

    @property
    def usable(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict:
        return {
            "sample_id": self.sample_id,
            "split": self.split,
            "seq": self.seq,
            "t": self.t,
            "l1": str(self.l1),
            "r1": str(self.r1),
            "l2": str(self.l2),
            "r2": str(self.r2),
            "gt": {k: str(v) for k, v in self.gt.items()},
            "calib": None if self.calib is None else str(self.calib),
            "size": None if self.size is None else list(self.size),
            "problems": list(self.problems),
        }


@dataclass(frozen=True)
class Discovery:
    """Every split found under ``root``.

    ``splits``: split name -> samples sorted by (seq, t). ``split_dirs``: split -> folder it was read from.
    ``split_problems``: split -> problems of the folder itself (stray names, missing folders, a
    multiview sequence's missing frames); they are also on the samples they affect.
    ``info``: notes that are not problems (unrecognised top-level folders, which calibration was used).
    """

    root: Path
    layout: str
    splits: dict[str, list[Sample]]
    split_dirs: dict[str, Path] = field(default_factory=dict)
    split_problems: dict[str, list[str]] = field(default_factory=dict)
    info: tuple[str, ...] = ()

    @property
    def problems(self) -> tuple[str, ...]:
        """Every problem, folder-level first, then per sample, each prefixed with where it is."""
        out = [f"{split}: {p}" for split, ps in self.split_problems.items() for p in ps]
        for samples in self.splits.values():
            out += [f"{s.sample_id}: {p}" for s in samples for p in s.problems]
        return tuple(out)

    @property
    def unusable(self) -> list[Sample]:
        return [s for samples in self.splits.values() for s in samples if s.problems]

    def summary(self, split: str) -> dict:
        """Counts for one split: samples, usable, with GT, per GT folder, sizes, calibration."""
        samples = self.splits[split]
        folders = Counter(k for s in samples for k in s.gt)
        sizes = Counter(f"{s.size[0]}x{s.size[1]}" for s in samples if s.size)
        return {
            "dir": str(self.split_dirs.get(split, "")),
            "samples": len(samples),
            "usable": sum(1 for s in samples if not s.problems),
            "unusable": sum(1 for s in samples if s.problems),
            "sequences": sorted({s.seq for s in samples}),
            "with_gt": sum(1 for s in samples if s.gt),
            "gt_folders": {k: folders[k] for k in GT_FOLDERS if folders[k]},
            "gt_absent": [k for k in GT_FOLDERS if not folders[k]],
            "sizes": dict(sorted(sizes.items())),
            "with_calib": sum(1 for s in samples if s.calib is not None),
            "problems": list(self.split_problems.get(split, [])),
        }

    def to_dict(self) -> dict:
        """JSON-ready: root, layout, per split its summary and samples, all problems, info."""
        return {
            "root": str(self.root),
            "layout": self.layout,
            "splits": {
                name: {**self.summary(name), "items": [s.to_dict() for s in samples]}
                for name, samples in self.splits.items()
            },
            "problems": list(self.problems),
            "unusable": len(self.unusable),
            "info": list(self.info),
        }
