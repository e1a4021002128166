"""``opencv-raw``: the OpenCV teacher with its consistency checks kept beside the labels, not applied to them.

The Table 2 proxies of docs/results.md. Its label sets record the teacher as
``distill.reproduce.teacher:RawOpenCVTeacher`` (the name the Table 2 presets pass), which the registry resolves
to this class (distill.teachers.registry.ALIASES).

The paper's proxies (netdef stacks) are dense; the default ``opencv`` teacher zeroes every pixel that
fails its left-right / forward-backward checks, so a "filtered vs unfiltered" comparison is impossible
with it. ``RawOpenCVTeacher`` computes exactly the same SGBM + DIS estimates and checks, but stores:

    d1, d2, flow     raw estimates (0 only where SGBM has no estimate at all / D2 cannot be warped)
    valid[c]         "has an estimate" (SGBM match, DIS everywhere, D2 warpable from matched taps)
    extras consistent_<c>   the default teacher's valid masks (LR check, FB check, D2 from LR-valid taps)

so Px rows train on dense proxies (as the paper) and the filtered row ANDs ``consistent_<c>`` into the
validity (distill.training.stages.Selection.valid_with = "consistent").
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from distill.labels.schema import Labels
from distill.teachers.opencv import OpenCVConfig, OpenCVTeacher
from distill.teachers.opencv_flow import dense_flow, fb_check
from distill.teachers.opencv_stereo import lr_check, sgbm_left, sgbm_right
from distill.teachers.warp import backward_warp

MASK_PREFIX = "consistent"


class RawOpenCVTeacher(OpenCVTeacher):
    """SGBM + DIS with checks as extras. ``num_disparities`` (str or int, from teacher kwargs) overrides SGBM's."""

    name = "opencv-raw"
    version = OpenCVTeacher.version + "-raw1"

    def __init__(self, config: OpenCVConfig | None = None, device: str = "cpu",
                 num_disparities: int | str | None = None, **kw: object) -> None:
        config = config if config is not None else OpenCVConfig()
        if num_disparities is not None:
            config = replace(config, stereo=replace(config.stereo, num_disparities=int(num_disparities)))
        super().__init__(config, device, **kw)

    def info(self):
        return replace(super().info(), name=self.name, version=self.version, extras=("valid", "confidence",
                                                                                      "consistent_d1/d2/flow"))

    def _stereo(self, left: np.ndarray, right: np.ndarray):
        cfg = self.config.stereo
        d, has = sgbm_left(left, right, cfg)
        d_r, has_r = sgbm_right(left, right, cfg)
        ok, conf = lr_check(d, has, d_r, has_r, cfg.lr_max_diff)
        return d, has, ok, conf

    def predict_one(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> Labels:
        """One sample: each input H×W×3 uint8 RGB."""
        cfg = self.config
        d1, has1, ok1, c1 = self._stereo(l1, r1)
        flow = dense_flow(l1, l2, cfg.flow)
        okf, cf = fb_check(flow, dense_flow(l2, l1, cfg.flow), cfg.flow.fb_alpha, cfg.flow.fb_beta)
        d2_t2, has2_t2, ok2_t2, c2_t2 = self._stereo(l2, r2)
        d2, has2 = backward_warp(d2_t2, flow, valid=has2_t2, min_weight=cfg.d2_min_weight)
        _, ok2 = backward_warp(d2_t2, flow, valid=ok2_t2, min_weight=cfg.d2_min_weight)
        ok2 = ok2 & okf
        c2_w, _ = backward_warp(c2_t2, flow)
        c2 = np.where(ok2, np.clip(c2_w, 0.0, 1.0) * cf, 0.0).astype(np.float32)
        has_f = np.ones(flow.shape[:2], bool)
        labels = Labels(
            d1=np.where(has1, d1, 0.0).astype(np.float32),
            d2=np.where(has2, d2, 0.0).astype(np.float32),
            flow=flow.astype(np.float32),
            valid={"d1": has1, "d2": has2, "flow": has_f},
            confidence={"d1": c1, "d2": c2, "flow": cf},
            extras={f"{MASK_PREFIX}_d1": ok1, f"{MASK_PREFIX}_d2": ok2, f"{MASK_PREFIX}_flow": okf},
        )
        return labels.validate(self.name)
