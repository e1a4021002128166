"""Validation during training: run DWARF.predict on held-out GT pairs and pool the devkit counters."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from distill.labels.kitti_png import read_disp_png, read_flow_png, read_image, read_obj_map
from distill.labels.shard import IMAGE_KEYS
from distill.metrics import evaluate_sample
from distill.metrics.dirs import GT_FOLDERS

GT_NAMES = tuple(g for pair in GT_FOLDERS.values() for g in pair)  # the six scored GT folders


@dataclass(frozen=True)
class ValSample:
    """One held-out pair: the 4 image paths and its GT folder → file mapping (distill.kitti.Sample.gt)."""

    sample_id: str
    images: Mapping[str, Path]
    gt: Mapping[str, Path]


def load_val(sample: ValSample) -> tuple[dict, dict, np.ndarray | None]:
    """(uint8 images, GT folder → (values, valid), obj_map or None)."""
    imgs = {k: read_image(sample.images[k]) for k in IMAGE_KEYS}
    gt = {}
    for name in GT_NAMES:
        if name in sample.gt:
            gt[name] = (read_flow_png if name.startswith("flow") else read_disp_png)(sample.gt[name])
    obj = read_obj_map(sample.gt["obj_map"]) if "obj_map" in sample.gt else None
    return imgs, gt, obj


def _t(img: np.ndarray, device) -> torch.Tensor:
    return torch.from_numpy(img).permute(2, 0, 1)[None].float().div(255).to(device)


@torch.no_grad()
def evaluate_model(model, samples: Sequence[ValSample], device: str = "cpu", cache: dict | None = None) -> dict:
    """Devkit rates pooled over ``samples``: {"D1-all": %, "D2-all", "Fl-all", "SF-all", ...(noc)}.

    ``cache`` (a dict the caller keeps) holds decoded samples between calls.
    """
    was_training = model.training
    model.eval()
    pooled: dict = {}
    for s in samples:
        if cache is not None and s.sample_id in cache:
            imgs, gt, obj = cache[s.sample_id]
        else:
            imgs, gt, obj = load_val(s)
            if cache is not None:
                cache[s.sample_id] = (imgs, gt, obj)
        out = model.predict(*(_t(imgs[k], device) for k in IMAGE_KEYS))
        pred = {"disp_0": (out["d1"][0, 0].cpu().numpy(), None), "disp_1": (out["d2"][0, 0].cpu().numpy(), None),
                "flow": (out["flow"][0].permute(1, 2, 0).cpu().numpy(), None)}
        for name, counts in evaluate_sample(gt, pred, obj).items():
            pooled[name] = pooled[name] + counts if name in pooled else counts
    model.train(was_training)
    names = {"disp_occ_0": "D1", "disp_occ_1": "D2", "flow_occ": "Fl", "scene_flow_occ": "SF"}
    out: dict = {}
    for key, short in names.items():
        for occ, suffix in (("occ", "all"), ("noc", "noc")):
            k = key.replace("occ", occ)
            if k in pooled:
                out[f"{short}-{suffix}"] = 100.0 * pooled[k].rates()["all"]
    return out
