"""Minimal reproduction: oneDNN's bf16 backward of a dilated 3×3 conv on a channels_last input kills the process.

    python benchmarks/dilated_bf16_repro.py [--channels-first] [--fp32] [--dilation 16] [--size 48x112]

One conv2d, 24 → 16 channels, 3×3, padding = dilation, on a 4×24×H×W channels_last bf16 input; forward and
backward five times. Seen on a 2-core AMD EPYC (family 26, AVX-512 with avx512_bf16), torch 2.13.0+cpu and
2.14.1: exit 139 (SIGSEGV) at dilations 4, 8 and 16 on 40×100 and 48×112 maps; exit 0 at dilations 1 and 2,
at 32×80, with 32 → 32 or 96 → 64 channels, NCHW (``--channels-first``) or fp32 (``--fp32``). That is the tiny
student's context net (its 24 → 16 layer at dilation 16) at training crops from 448×160 up, so the context
nets' dilated convs run in fp32 under autocast (distill.student.refine.DilatedConv2d). Prints "ok" when it
survives.
"""

from __future__ import annotations

import argparse

import torch
import torch.nn.functional as F


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--channels-first", action="store_true")
    ap.add_argument("--fp32", action="store_true")
    ap.add_argument("--dilation", type=int, default=16)
    ap.add_argument("--size", default="48x112", help="H x W of the map")
    args = ap.parse_args()
    h, w = (int(v) for v in args.size.split("x"))
    dt = torch.float32 if args.fp32 else torch.bfloat16
    fmt = torch.contiguous_format if args.channels_first else torch.channels_last
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4, 24, h, w, generator=g).to(dt).contiguous(memory_format=fmt).requires_grad_()
    weight = torch.randn(16, 24, 3, 3, generator=g).to(dt).requires_grad_()
    bias = torch.zeros(16, dtype=dt, requires_grad=True)
    for _ in range(5):
        F.conv2d(x, weight, bias, padding=args.dilation, dilation=args.dilation).float().sum().backward()
    print("ok")


if __name__ == "__main__":
    main()
