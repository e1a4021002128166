"""Does a checkpoint look at R1, L2 and R2? distill.student.views' two probes on a tree's pairs, as JSON.

    .venv/bin/python experiments/views/views.py --root TREE [--split multiview] [--sequences 44-47] CKPT [CKPT ...]

For each checkpoint: static_flow (mean |flow| on the unmoved pair L1, R1, L1, R1 over the ordinary mean |flow|)
and same_view_d1 (mean |D1| with R1 replaced by L1 over the ordinary mean |D1|). 0: the views are matched; 1:
they are ignored and the estimate comes from L1 alone. Pairs: the split's pairs of those sequences (every
``--every``-th). Figures: docs/student.md, "Does the student match?".
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--root", type=Path, required=True, help="a KITTI tree (or a `distill synth` tree)")
    ap.add_argument("--split", default="multiview")
    ap.add_argument("--sequences", default="44-47")
    ap.add_argument("--every", type=int, default=5, help="take every n-th pair")
    args = ap.parse_args()
    import torch

    from distill.kitti import list_samples
    from distill.kitti.sequences import parse_sequences
    from distill.labels.kitti_png import read_image
    from distill.machine import machine
    from distill.student.checkpoint import load_checkpoint
    from distill.student.views import view_reliance

    torch.set_num_threads(1)
    samples = list_samples(args.root, args.split, parse_sequences(args.sequences))[:: args.every]
    if not samples:
        ap.error(f"--root {args.root}: no {args.split} pairs in sequences {args.sequences}")
    pairs = [{k: read_image(getattr(s, k)) for k in ("l1", "r1", "l2", "r2")} for s in samples]
    out = {"machine": machine(), "root": str(args.root), "split": args.split, "pairs": len(pairs), "checkpoints": {}}
    for path in args.checkpoints:
        model, _ = load_checkpoint(path)
        out["checkpoints"][str(path)] = {k: round(v, 4) for k, v in view_reliance(model, pairs).items()}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
