"""The deployed stacks (docs/teachers_netdef.md), in model space: netdef-normalised images at H'×W'
(multiples of 64), disparities ≤ 0 and flow in px of that resolution. Pre/post-processing: adapters.py.

Residual stacking: net2/net3 predict residuals; at their output level the previous net's disparity/flow
(resampled to that size, values not rescaled) and its occlusion *softmax* are added to the raw logits.
The decoder passes the raw prediction upwards (encoder_decoder.py ``refine``), so only the final level's
mod_func shapes the deployed output.
"""

from __future__ import annotations

import torch
from torch import nn

from distill.teachers.netdef.blocks import resample, tf_resize, warp
from distill.teachers.netdef.flownet_c import ArchitectureC
from distill.teachers.netdef.flownet_s import ArchitectureS

SCALE = 0.05  # scale(x, 0.05): only on flow/disparity fed as an input to the next net


def _neg_relu(x: torch.Tensor) -> torch.Tensor:
    return torch.clamp(x, max=0.0)


class DispNetCSS(nn.Module):
    """DispNet3/CSS(-ft-kitti): 116,058,783 parameters.

    forward(L, R) → dict disp B×1×H'×W' (≤ 0 in practice), occ B×2×H'×W' logits, db B×2×H'×W' logits.
    """

    def __init__(self) -> None:
        super().__init__()
        self.net1 = ArchitectureC(3, corr="1d")
        self.net2 = ArchitectureS(12, 3, exit_after=2)
        self.net3 = ArchitectureS(12, 5, exit_after=0)

    def _input(self, left: torch.Tensor, right: torch.Tensor, disp: torch.Tensor, occ: torch.Tensor):
        size = left.shape[-2:]
        d_up = tf_resize(disp, size)  # differentiable_resample, no value scaling
        o_up = torch.softmax(tf_resize(occ, size), 1)  # the DispNet stack uses TF's resize for occ too
        warped = warp(right, torch.cat([d_up, torch.zeros_like(d_up)], 1))
        return torch.cat([left, right, SCALE * d_up, warped, o_up], 1), d_up, o_up

    def forward(self, left: torch.Tensor, right: torch.Tensor) -> dict[str, torch.Tensor]:
        p1 = self.net1(left, right)
        disp, occ = _neg_relu(p1[:, :1]), p1[:, 1:3]  # mod_func neg_relu on net1's disparity
        x, d_up, o_up = self._input(left, right, disp, occ)
        p2 = self.net2(x)
        disp, occ = p2[:, :1] + resample(d_up, p2.shape[-2:]), p2[:, 1:3] + resample(o_up, p2.shape[-2:])
        x, d_up, o_up = self._input(left, right, disp, occ)
        p3 = self.net3(x, left)
        return {"disp": p3[:, :1] + d_up, "occ": p3[:, 1:3] + o_up, "db": p3[:, 3:5]}


class FlowNetCSS(nn.Module):
    """FlowNet3/CSS(-ft-kitti): 117,010,618 parameters.

    forward(img0, img1) → dict flow B×2×H'×W' (px), occ B×2×H'×W' logits, mb B×2×H'×W' logits.
    """

    def __init__(self) -> None:
        super().__init__()
        self.net1 = ArchitectureC(4, corr="2d")
        self.net2 = ArchitectureS(13, 4, exit_after=2)
        self.net3 = ArchitectureS(13, 6, exit_after=0)

    def _input(self, img0: torch.Tensor, img1: torch.Tensor, flow: torch.Tensor, occ: torch.Tensor):
        size = img0.shape[-2:]
        f_up = tf_resize(flow, size)
        o_up = torch.softmax(resample(occ, size), 1)  # the FlowNet stack uses lmbspecialops resample here
        return torch.cat([img0, img1, SCALE * f_up, warp(img1, f_up), o_up], 1), f_up, o_up

    def forward(self, img0: torch.Tensor, img1: torch.Tensor) -> dict[str, torch.Tensor]:
        p1 = self.net1(img0, img1)
        x, f_up, o_up = self._input(img0, img1, p1[:, :2], p1[:, 2:4])
        p2 = self.net2(x)
        flow, occ = p2[:, :2] + resample(f_up, p2.shape[-2:]), p2[:, 2:4] + resample(o_up, p2.shape[-2:])
        x, f_up, o_up = self._input(img0, img1, flow, occ)
        p3 = self.net3(x, img0)
        return {"flow": p3[:, :2] + f_up, "occ": p3[:, 2:4] + o_up, "mb": p3[:, 4:6]}


class OccFill(nn.Module):
    """SceneFlow/occ-fill(-kitti): a full-resolution FlowNet-S under ``refine_disp/``; 38,760,621 parameters.

    forward(L_t1, D2 B×1 (≤ 0, t2 grid), F1 B×2, occ B×1 hard 0/1) → D_{1←2} B×1×H'×W' (≤ 0, t1 grid).
    """

    def __init__(self) -> None:
        super().__init__()
        self.refine_disp = ArchitectureS(5, 1, exit_after=0)

    def forward(self, left: torch.Tensor, disp2: torch.Tensor, flow: torch.Tensor, occ: torch.Tensor) -> torch.Tensor:
        warped = warp(disp2, flow)  # D2 read at each t1 pixel's t2 position; 0 outside the frame
        p = self.refine_disp(torch.cat([left, SCALE * warped, occ], 1), left)
        return _neg_relu(p + warped)


STACKS: dict[str, type[nn.Module]] = {"dispnet-css": DispNetCSS, "flownet-css": FlowNetCSS, "occ-fill": OccFill}
