"""The image size a student was trained at (its scale) and which size a prediction runs at.

A DWARF learns disparities and flow in px of the frames it trained on: run on frames 4× wider, every
displacement is 4× longer than any it saw. A checkpoint records its scale in its provenance as
``provenance["scale"] = {"width": W, "height": H, "crop": [w, h], "source": ...}`` (px; W×H the frames the crops
were cut from, written by ``distill train``); a shipped student's scale is its record's synthetic tree size
(``pretrain.synth``, distill/student/pretrained/), read when its file is loaded.

Rule of ``scale="auto"``: an input W_in×H_in runs at ``trained_width × round(H_in · trained_width / W_in)``
(the width matched, the aspect kept): KITTI's 1242×375 runs at 320×97 for the 320×128 shipped students. An
input whose width is within ±10 % of the trained width (NEAR) runs at its own size: KITTI's frames, 1224 to
1242 px wide, are not resampled for a student trained on one of them.
``"native"`` runs at the input's size; a student whose input is more than 2× (or under ½ of) its trained
width or height there gets one warning line (:func:`far_from_scale`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

SHIPPED = Path(__file__).resolve().parent / "pretrained"  # the shipped students' folder (distill.student.pretrained)
SCALES = ("auto", "native")  # predict_pair / predict_split / distill predict / StudentTeacher's scale=
NEAR = 0.1  # auto leaves an input whose width is within this fraction of the trained width at its size
FAR = 2.0  # a native run more than FAR× (or under 1/FAR of) the trained width or height is warned about


@dataclass(frozen=True)
class TrainedScale:
    """The frames a student learned at: ``width`` × ``height`` in px, the training ``crop`` (w, h) px when known,
    and ``source``: where the numbers come from ("frames", "crop", "record <name>")."""

    width: int
    height: int
    crop: tuple[int, int] | None = None
    source: str = "frames"

    def to_dict(self) -> dict:
        """Plain values for a checkpoint's provenance or a JSON summary."""
        return {"width": self.width, "height": self.height,
                "crop": list(self.crop) if self.crop else None, "source": self.source}

    @classmethod
    def from_dict(cls, d: dict) -> TrainedScale:
        crop = d.get("crop")
        return cls(int(d["width"]), int(d["height"]), tuple(int(c) for c in crop) if crop else None,
                   str(d.get("source", "frames")))

    def text(self) -> str:
        return f"{self.width}×{self.height}"


def check_scale(scale: str) -> str:
    """``scale`` when it is "auto" or "native"; ConfigError else."""
    from distill.labels.errors import ConfigError

    if scale not in SCALES:
        raise ConfigError(f"--scale must be one of {', '.join(SCALES)}, got {scale!r}")
    return scale


def from_provenance(provenance: dict | None) -> TrainedScale | None:
    """The scale a checkpoint's provenance records, or None (a checkpoint written before it was recorded)."""
    d = (provenance or {}).get("scale")
    if not isinstance(d, dict) or not d.get("width") or not d.get("height"):
        return None
    return TrainedScale.from_dict(d)


def from_record(record: dict) -> TrainedScale | None:
    """A shipped student's scale from its record: the synthetic frames it pre-trained on (``pretrain.synth``
    width × height) and its crop (``pretrain.crop``); None when the record names neither."""
    pre = record.get("pretrain") or {}
    synth = pre.get("synth") or record.get("tree") or {}
    crop = tuple(int(c) for c in pre["crop"]) if pre.get("crop") else None
    if synth.get("width") and synth.get("height"):
        return TrainedScale(int(synth["width"]), int(synth["height"]), crop, f"record {record.get('name', '?')}")
    if crop:
        return TrainedScale(crop[0], crop[1], crop, f"record {record.get('name', '?')} (crop)")
    return None


def shipped_record(path: str | Path) -> dict | None:
    """The record of the shipped file at ``path`` (a ``.pt`` of distill/student/pretrained/), or None for any
    other file."""
    path = Path(path).resolve()
    if path.parent != SHIPPED:
        return None
    for record_file in sorted(SHIPPED.glob("*.json")):
        record = json.loads(record_file.read_text())
        if record.get("file") == path.name:
            return record
    return None


def trained_scale_of(path: str | Path, provenance: dict | None) -> TrainedScale | None:
    """The scale a checkpoint's provenance records, else its shipped record's (a file of
    distill/student/pretrained/), else None."""
    found = from_provenance(provenance)
    if found is None:
        record = shipped_record(path)
        found = from_record(record) if record is not None else None
    return found


def run_size(trained: TrainedScale | None, size: tuple[int, int], scale: str) -> tuple[int, int]:
    """(W, H) px the network runs at for an input of ``size`` (W, H) px: the input's size for "native", an
    unknown scale or a width within NEAR of the trained one, else the trained width and the height that keeps
    the input's aspect (at least 1 px)."""
    check_scale(scale)
    w, h = size
    if scale == "native" or trained is None or abs(w / trained.width - 1) <= NEAR:
        return w, h
    return trained.width, max(1, round(h * trained.width / w))


def far_from_scale(trained: TrainedScale | None, size: tuple[int, int]) -> str | None:
    """One warning line when the network runs at ``size`` (W, H) px far from its trained scale (more than FAR×
    or under 1/FAR of its width or height), else None (also for an unknown scale)."""
    if trained is None:
        return None
    rw, rh = size[0] / trained.width, size[1] / trained.height
    if max(rw, rh) <= FAR and min(rw, rh) >= 1 / FAR:
        return None
    return (f"warning: the student was trained at {trained.text()} px and runs at {size[0]}×{size[1]} px "
            f"({rw:.2g}× its width, {rh:.2g}× its height): its disparities and flow there are unreliable; "
            "--scale auto runs it at its scale")
