"""Where a student's optical flow fails, against the OpenCV teacher's on the same pairs.

    .venv/bin/python experiments/flow_errors/flow_errors.py --root KITTI --sequences 160-199 [--checkpoint CKPT ...]
        [--json OUT]

For every pair 10→11 of ``--sequences`` with flow GT (``flow_occ``), the pixels are binned by the length of
their GT flow; per bin and source (each ``--checkpoint``, default the shipped ``tiny-synth320``, and the
teacher's DIS flow, ``distill.teachers.opencv_flow.dense_flow`` with its default config: the proxies' flow) it
reports the share of the GT pixels, the devkit outlier rate (> 3 px and > 5 %), the mean end-point error,
the mean length of the estimate along the GT direction over the GT length (1 = right length) and the mean
error across it (px). It also splits the outliers by where the pixels lie: 8 bands of rows and 10 of columns,
each with the share of uniform random training crops of ``--crop W H`` (default 256 64, the cpu preset's) that
contain it. Prints markdown tables; ``--json`` writes every number with the machine.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

BINS = (0.0, 2.0, 5.0, 10.0, 20.0, 40.0, float("inf"))  # |GT flow| in px


def bin_stats(est: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per bin of |gt|: [pixels, outliers, Σ EPE, Σ along/|gt|, Σ |across|]. est, gt: H×W×2 px; valid: H×W."""
    from distill.metrics import flow_outliers

    out, err = flow_outliers(gt, est)  # the devkit's rule and end-point distance
    mag = np.linalg.norm(gt, axis=-1)
    unit = gt / np.maximum(mag, 1e-6)[..., None]
    along = (est * unit).sum(-1) / np.maximum(mag, 1e-6)
    across = np.abs(est[..., 0] * unit[..., 1] - est[..., 1] * unit[..., 0])
    rows = []
    for lo, hi in zip(BINS[:-1], BINS[1:], strict=True):
        m = valid & (mag >= lo) & (mag < hi)
        rows.append([m.sum(), out[m].sum(), err[m].sum(), along[m].sum(), across[m].sum()])
    return np.asarray(rows, dtype=np.float64)


def band_stats(est: np.ndarray, gt: np.ndarray, valid: np.ndarray, bands: tuple[int, int] = (8, 10)):
    """Per band of rows and of columns: ([pixels, outliers] × row bands, [pixels, outliers] × column bands)."""
    from distill.metrics import flow_outliers

    out = flow_outliers(gt, est)[0] & valid
    per_axis = []
    for axis, n in zip((1, 0), bands, strict=True):  # sum over columns → per row; over rows → per column
        px, ol = valid.sum(axis), out.sum(axis)
        edges = np.linspace(0, px.size, n + 1).round().astype(int)
        per_axis.append(np.asarray([[px[a:b].sum(), ol[a:b].sum()] for a, b in zip(edges[:-1], edges[1:], strict=True)],
                                   dtype=np.float64))
    return per_axis[0], per_axis[1]


def crop_coverage(size: int, crop: int) -> np.ndarray:
    """P(index i lies in a uniform random window of ``crop`` of ``size``) for i = 0..size−1 (1 when crop ≥ size)."""
    offsets = max(size - crop, 0) + 1
    i = np.arange(size)
    return (np.minimum(i, offsets - 1) - np.maximum(0, i - crop + 1) + 1) / offsets


def summarise_bands(acc: np.ndarray, coverage: np.ndarray) -> list[dict]:
    """Rows of ``band_stats`` with each band's pixel span and its mean crop coverage."""
    edges = np.linspace(0, coverage.size, len(acc) + 1).round().astype(int)
    return [{"span_px": [int(a), int(b)], "share_%": 100 * pix / max(acc[:, 0].sum(), 1.0),
             "outliers_%": 100 * outl / max(pix, 1.0), "crop_coverage": float(coverage[a:b].mean())}
            for (a, b), (pix, outl) in zip(zip(edges[:-1], edges[1:], strict=True), acc, strict=True)]


def summarise(acc: np.ndarray) -> list[dict]:
    n = acc[:, 0]
    total = n.sum()
    out = []
    for (lo, hi), (pix, outl, epe, along, across) in zip(zip(BINS[:-1], BINS[1:], strict=True), acc, strict=True):
        d = max(pix, 1.0)
        out.append({"bin_px": [lo, hi], "share_%": 100 * pix / total, "outliers_%": 100 * outl / d,
                    "epe_px": epe / d, "length_ratio": along / d, "across_px": across / d})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, required=True, help="KITTI tree with data_scene_flow/training")
    ap.add_argument("--sequences", required=True, help="e.g. 160-199")
    ap.add_argument("--checkpoint", type=Path, action="append", default=[], help="student weights (repeatable)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--crop", type=int, nargs=2, default=(256, 64), metavar=("W", "H"),
                    help="the training crop whose coverage of each band is reported")
    args = ap.parse_args()

    import torch

    from distill import load_checkpoint, predict_pair
    from distill.kitti.sequences import parse_sequences
    from distill.labels.kitti_png import read_flow_png, read_image
    from distill.machine import machine
    from distill.student.pretrained import load_pretrained, pretrained_path
    from distill.teachers.opencv_flow import FlowConfig, dense_flow

    torch.set_num_threads(args.threads)
    seqs = parse_sequences(args.sequences)
    base = args.root / "data_scene_flow" / "training"
    students = {str(c): load_checkpoint(c, map_location="cpu")[0] for c in args.checkpoint}
    if not students:
        students = {str(pretrained_path("tiny-synth320")[0]): load_pretrained("tiny-synth320")[0]}
    acc = {name: np.zeros((len(BINS) - 1, 5)) for name in [*students, "teacher (DIS)"]}
    rows = {name: np.zeros((8, 2)) for name in acc}
    cols = {name: np.zeros((10, 2)) for name in acc}
    size = None
    pairs = 0
    for s in seqs:
        img = {(c, f): base / f"image_{c}" / f"{s:06d}_{f}.png" for c in (2, 3) for f in (10, 11)}
        gt_file = base / "flow_occ" / f"{s:06d}_10.png"
        if not gt_file.exists():
            continue
        gt, valid = read_flow_png(gt_file)
        if size not in (None, gt.shape[:2]):
            sys.exit(f"{gt_file}: {gt.shape[1]}x{gt.shape[0]}, the other pairs are {size[1]}x{size[0]}")
        size = gt.shape[:2]
        ests = {name: predict_pair(model, img[2, 10], img[3, 10], img[2, 11], img[3, 11])["flow"]
                for name, model in students.items()}
        ests["teacher (DIS)"] = dense_flow(read_image(img[2, 10]), read_image(img[2, 11]), FlowConfig())
        for name, est in ests.items():
            acc[name] += bin_stats(est, gt, valid)
            r, c = band_stats(est, gt, valid)
            rows[name] += r
            cols[name] += c
        pairs += 1
    if not pairs:
        sys.exit(f"{base}: no flow_occ GT for sequences {args.sequences}")
    cover_rows, cover_cols = crop_coverage(size[0], args.crop[1]), crop_coverage(size[1], args.crop[0])
    result = {"root": str(args.root), "sequences": args.sequences, "pairs": pairs, "machine": machine(),
              "crop": list(args.crop),
              "sources": {name: {"Fl-all_%": 100 * a[:, 1].sum() / a[:, 0].sum(), "bins": summarise(a),
                                 "row_bands": summarise_bands(rows[name], cover_rows),
                                 "column_bands": summarise_bands(cols[name], cover_cols)}
                          for name, a in acc.items()}}
    print(f"{pairs} pairs of {args.root}, sequences {args.sequences}\n")
    print("| source | Fl-all | |GT flow| px | share of pixels | outliers | EPE px | length ratio | across px |")
    print("|---|---|---|---|---|---|---|---|")
    for name, r in result["sources"].items():
        for i, b in enumerate(r["bins"]):
            first = ("/".join(Path(name).parts[-3:]), f"{r['Fl-all_%']:.1f} %") if i == 0 else ("", "")
            lo, hi = b["bin_px"]
            print(f"| {first[0]} | {first[1]} | {lo:g}–{hi:g} | {b['share_%']:.1f} % | {b['outliers_%']:.1f} % | "
                  f"{b['epe_px']:.2f} | {b['length_ratio']:.2f} | {b['across_px']:.2f} |")
    for kind in ("row_bands", "column_bands"):
        spans = next(iter(result["sources"].values()))[kind]
        print(f"\n| outliers by {kind.replace('_', ' ')} | " + " | ".join(f"{b['span_px'][0]}–{b['span_px'][1]}"
                                                                       for b in spans) + " |")
        print("|---" * (len(spans) + 1) + "|")
        print(f"| crop {args.crop[0]}×{args.crop[1]} coverage | " + " | ".join(f"{b['crop_coverage']:.2f}"
                                                                          for b in spans) + " |")
        for name, r in result["sources"].items():
            print(f"| {'/'.join(Path(name).parts[-3:])} | " + " | ".join(f"{b['outliers_%']:.1f} %" for b in r[kind])
                  + " |")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
