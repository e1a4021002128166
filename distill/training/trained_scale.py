"""The scale a stage trains at, for its checkpoint's provenance (``provenance["scale"]``, distill.student.scale).

A crop does not change the size of what the network sees, so the scale is the frames': the image size of the
stage's first training pair (a tree's, or FlyingThings3D's for schedule ft3d), read once when the stage's
weights are exported, with the stage's crop beside it. Where no pair can be read the crop stands in (source
"crop").
"""

from __future__ import annotations

from distill.training.data import StoreSource
from distill.training.plan import Plan


def _first_pair(plan: Plan, stage_index: int):
    req = plan.request
    if req.schedule == "ft3d":
        from distill.training.ft3d import FT3DSource

        return FT3DSource(req.ft3d, "train")
    items = plan.items[stage_index] if stage_index < len(plan.items) else ()
    return StoreSource(plan.stores, items[:1], req.root, req.images) if items else None


def stage_scale(plan: Plan, stage_index: int) -> dict:
    """{"width", "height": px of the stage's frames, "crop": [w, h] px, "source": "frames" | "crop"}: plain
    values (distill.student.scale.TrainedScale.to_dict)."""
    from distill.student.scale import TrainedScale

    crop = tuple(int(c) for c in plan.stages[stage_index].augment.crop)
    try:
        src = _first_pair(plan, stage_index)
        if src is not None and len(src):
            h, w = src.load(0)[0]["l1"].shape[:2]
            return TrainedScale(int(w), int(h), crop, "frames").to_dict()
    except (OSError, KeyError, ValueError):  # the weights are written regardless; the crop stands in
        pass
    return TrainedScale(crop[0], crop[1], crop, "crop").to_dict()
