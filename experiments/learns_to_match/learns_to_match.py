"""Can the tiny DWARF learn to match? Pure translations, where nothing but matching can give the answer.

    .venv/bin/python experiments/learns_to_match/learns_to_match.py [--steps 400] [--texture noise|tree --tree DIR]
        [--threads 1]

Every sample is one texture seen four times: R1 is L1 moved by a disparity d ~ U[0, 8] px, L2 by a flow
(u, v) ~ U[−6, 6] × U[−4, 4] px, R2 by both, each constant over the 128×64 image. L1 alone says nothing about
d, u or v, so a student that does not match stays at the labels' spread (the "mono" column: the mean absolute
deviation of the batch's labels from their mean, the error of the best constant), while one that matches goes far
below it. Trained with the FlyingThings3D loss form, Adam lr 1e-3, batch 4, from each config's initialisation.

Configs: ``official`` (Xavier init, correlation of raw features: the official code), ``kaiming`` (He init),
``unit`` (He init, correlation of unit-length features: the tiny variant). ``--texture tree`` takes the textures
from a synthetic tree's multiview images (the pre-training tree) instead of upsampled noise.
Prints JSON with the machine; figures in docs/student.md, "Correlation of unit features".
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

SIZE = (128, 64)  # (W, H)
MARGIN = 16  # px of texture beyond each side, for the moves
CONFIGS = {"official": {"init": "xavier", "cosine": False}, "kaiming": {"init": "kaiming", "cosine": False},
           "unit": {"init": "kaiming", "cosine": True}}


def _textures(kind: str, tree: Path | None):
    """A function rng, n → n×3×H×(W + 2·MARGIN) float textures in [0, 1]."""
    import torch
    import torch.nn.functional as F

    w, h = SIZE
    if kind == "noise":
        def draw(rng, n):
            base = torch.from_numpy(rng.random((n, 3, h // 2, (w + 2 * MARGIN) // 2), dtype=np.float32))
            return F.interpolate(base, size=(h, w + 2 * MARGIN), mode="bilinear", align_corners=False)
        return draw
    from distill.labels.kitti_png import read_image

    files = sorted((tree / "data_scene_flow_multiview" / "training" / "image_2").glob("*.png"))[::7][:200]
    if not files:
        raise SystemExit(f"--tree {tree}: no multiview images")
    images = [torch.from_numpy(read_image(f)).permute(2, 0, 1).float() / 255 for f in files]

    def draw(rng, n):
        out = []
        for i in rng.integers(0, len(images), n):
            img = images[i]
            y = rng.integers(img.shape[1] // 3, img.shape[1] - h + 1)  # below the sky
            x = rng.integers(0, img.shape[2] - (w + 2 * MARGIN) + 1)
            out.append(img[:, y:y + h, x:x + w + 2 * MARGIN])
        return torch.stack(out)
    return draw


def moved(tex, dx, dy):
    """out(x, y) = tex(x + MARGIN + dx, y + dy), bilinear, borders replicated: B×3×H×W."""
    import torch
    import torch.nn.functional as F

    n, _, th, tw = tex.shape
    w, h = SIZE
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    gx = (xs[None] + MARGIN + dx[:, None, None]) / (tw - 1) * 2 - 1
    gy = (ys[None] + dy[:, None, None]) / (th - 1) * 2 - 1
    return F.grid_sample(tex, torch.stack((gx, gy), -1), align_corners=True, padding_mode="border")


def batch(draw, rng, n: int = 4):
    """(l1, r1, l2, r2), d1 B×1×H×W, flow B×2×H×W (px): the moves of one texture each."""
    import torch

    from distill.training.translations import Moves

    m = Moves()  # the ranges of the pre-training's matching stage
    tex = draw(rng, n)
    d, u, v = (torch.from_numpy(rng.uniform(lo, hi, n).astype(np.float32))
               for lo, hi in (m.disparity, (-m.flow_x, m.flow_x), (-m.flow_y, m.flow_y)))
    zero = torch.zeros(n)
    # a point at x in L1 is at x − d in R1 and at x + u in L2: those views sample the texture at x + d, x − u
    views = (moved(tex, zero, zero), moved(tex, d, zero), moved(tex, -u, -v), moved(tex, d - u, -v))
    ones = torch.ones(n, 1, *SIZE[::-1])
    return views, d.view(n, 1, 1, 1) * ones, torch.stack((u, v), 1).view(n, 2, 1, 1) * ones


def run(config: str, steps: int, draw, seed: int = 0, every: int = 50) -> list[dict]:
    import torch

    from distill.student import build_student
    from distill.training.losses import LossConfig, masks4, targets, total_loss

    torch.manual_seed(seed)
    model = build_student("tiny", **CONFIGS[config])
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    rng, val_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1000)
    val = [batch(draw, val_rng) for _ in range(4)]  # the same 16 held-out samples at every point
    loss_cfg = LossConfig(form="ft3d")
    curve, t0 = [], time.perf_counter()
    for step in range(steps + 1):
        if step % every == 0 or step == steps:
            model.eval()
            with torch.no_grad():
                outs = [(model.predict(*v), d1, fl) for v, d1, fl in val]
            model.train()
            est_d1, est_fl = (torch.cat([o[key] for o, _, _ in outs]) for key in ("d1", "flow"))
            d1 = torch.cat([x for _, x, _ in outs])
            fl = torch.cat([x for _, _, x in outs])
            curve.append({"step": step, "seconds": round(time.perf_counter() - t0, 1),
                          "d1_epe": float((est_d1 - d1).abs().mean()),
                          "d1_mono": float((d1 - d1.mean()).abs().mean()),
                          "flow_epe": float((est_fl - fl).norm(dim=1).mean()),
                          "flow_mono": float((fl - fl.mean((0, 2, 3), keepdim=True)).norm(dim=1).mean())})
            print(json.dumps({"config": config, **curve[-1]}), file=sys.stderr, flush=True)
        if step == steps:
            break
        views, d1, fl = batch(draw, rng)
        ones = torch.ones_like(d1)
        loss, _ = total_loss(model, model(*views), targets(d1, d1, fl), masks4(ones, ones, ones), loss_cfg)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return curve


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--texture", choices=("noise", "tree"), default="noise")
    ap.add_argument("--tree", type=Path, help="a synthetic tree (for --texture tree)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    import torch

    from distill.machine import machine

    if args.texture == "tree" and args.tree is None:
        ap.error("--texture tree needs --tree DIR")
    torch.set_num_threads(args.threads)
    draw = _textures(args.texture, args.tree)
    configs = [c for c in args.configs.split(",") if c]
    bad = [c for c in configs if c not in CONFIGS]
    if bad:
        ap.error(f"--configs: unknown {bad}; choose from {', '.join(CONFIGS)}")
    out = {"machine": machine(), "steps": args.steps, "texture": args.texture, "size": SIZE,
           "curves": {c: run(c, args.steps, draw) for c in configs}}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
