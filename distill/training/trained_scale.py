"""The scale a stage trains at, for its checkpoint's provenance (``provenance["scale"]``, distill.student.scale).

A crop does not change the size of what the network sees, so the scale is the frames': the image size of the
stage's first training pair (read once, when the stage's weights are exported), with the stage's crop beside
it. A stage without pairs of a tree (ft3d) records its crop as its scale (source "crop").
"""

from __future__ import annotations

from distill.training.data import StoreSource
from distill.training.plan import Plan


def stage_scale(plan: Plan, stage_index: int) -> dict:
    """{"width", "height": px of the stage's frames, "crop": [w, h] px, "source": "frames" | "crop"}: plain
    values (distill.student.scale.TrainedScale.to_dict)."""
    from distill.student.scale import TrainedScale

    crop = tuple(int(c) for c in plan.stages[stage_index].augment.crop)
    items = plan.items[stage_index] if stage_index < len(plan.items) else ()
    if items:
        try:
            imgs, _ = StoreSource(plan.stores, items[:1], plan.request.root, plan.request.images).load(0)
            h, w = imgs["l1"].shape[:2]
            return TrainedScale(int(w), int(h), crop, "frames").to_dict()
        except (OSError, KeyError, ValueError):  # the weights are written regardless; the crop stands in
            pass
    return TrainedScale(crop[0], crop[1], crop, "crop").to_dict()
