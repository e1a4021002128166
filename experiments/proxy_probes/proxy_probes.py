"""Why the proxy rows level off: collect the ``experiments/lr_check/lr_check.py --probe`` cells of one preset and score
its proxies on the same validation pairs, into one JSON (docs/reproduce.md, "Why the proxy rows level off").

    python experiments/proxy_probes/proxy_probes.py --out runs/table2_cpu_st --preset cpu-translations-student \\
        --root runs/table2_cpu/kitti [--val 140-159] > docs/results/cpu_lr_check/proxy_probes.json

Every cell under OUT/lr_check/<row>/<preset>_lr…/ with a cell.json is one run: its row, probe (none for the
plain cell), final validation scores, convergence verdict, curve and ``flow_errors`` (its predictions' flow
end-point errors over the validation pairs' sparse GT). The proxies of the validation sequences' 10→11 pairs are
scored the same way against their sparse GT (data_scene_flow/training), the pixels and pairs the cells are
validated on: ``proxies_on_validation`` and ``proxies_flow_errors_on_validation``. ``student_on_training_pairs``:
each plain cell's final weights scored the same way on the first 30 training sequences' 10→11 pairs, beside their
proxies (``proxies_on_training_pairs``), to tell under-fitting (error on the pairs it trained on near its
validation error) from over-fitting.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # this checkout, not an installed copy

METRICS = {"F1-All": "flow_occ", "F1-Noc": "flow_noc", "D1-All": "disp_occ_0", "D2-All": "disp_occ_1",
           "SF-All": "scene_flow_occ"}


def proxy_scores(labels: Path, root: Path, sequences: list[int]) -> dict:
    """Devkit rates (%) of the proxies of pairs <seq>_10 against the training split's sparse GT."""
    from distill.kitti import list_samples
    from distill.labels.kitti_png import read_disp_png, read_flow_png, read_obj_map
    from distill.labels.store import LabelStore
    from distill.metrics import evaluate_sample

    store = LabelStore(labels)
    train = {s.sample_id: s for s in list_samples(root, "training", usable_only=False)}
    pooled = {}
    for seq in sequences:
        sample = train[f"kitti15/training/{seq:06d}_10"]
        gt = {k: (read_flow_png if k.startswith("flow") else read_disp_png)(p)
              for k, p in sample.gt.items() if k != "obj_map"}
        lab = store.read(f"kitti15/multiview/{seq:06d}_10")
        pred = {name: (lab.get(c), lab.valid[c]) for c, name in (("d1", "disp_0"), ("d2", "disp_1"), ("flow", "flow"))}
        for metric, counts in evaluate_sample(gt, pred, read_obj_map(sample.gt["obj_map"])).items():
            pooled[metric] = counts if metric not in pooled else pooled[metric] + counts
    return {col: round(100.0 * pooled[m].rates()["all"], 2) for col, m in METRICS.items()}


def flow_errors(flow_of, root: Path, sequences: list[int]) -> dict:
    """Flow end-point errors over the sparse GT of pairs <seq>_10: mean (px) and the shares under 1 px and in
    [1, 3) px. ``flow_of(seq)`` is an H×W×2 flow in px."""
    import numpy as np

    from distill.labels.kitti_png import read_flow_png

    errs = []
    for seq in sequences:
        gt, valid = read_flow_png(root / "data_scene_flow" / "training" / "flow_occ" / f"{seq:06d}_10.png")
        errs.append(np.linalg.norm(flow_of(seq) - gt, axis=-1)[valid])
    e = np.concatenate(errs)
    return {"epe_px": round(float(e.mean()), 3), "share_under_1px": round(float(np.mean(e < 1)), 4),
            "share_1_to_3px": round(float(np.mean((e >= 1) & (e < 3))), 4)}


def student_scores(checkpoint: Path, root: Path, sequences: list[int]) -> dict:
    """The checkpoint's devkit rates (%) on the training split's pairs <seq>_10."""
    from distill.metrics import evaluate_dirs
    from distill.student.predict import predict_split

    with tempfile.TemporaryDirectory() as tmp:
        predict_split(checkpoint, root, "training", tmp, sequences=sequences)
        result = evaluate_dirs(root / "data_scene_flow" / "training", tmp)
    return {col: round(100.0 * result.rates(m)["all"], 2) for col, m in METRICS.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="the table's OUT (lr_check cells and labels)")
    ap.add_argument("--preset", required=True)
    ap.add_argument("--root", type=Path, required=True, help="the table's --root")
    ap.add_argument("--lr", type=float, default=1e-4, help="lr0 of the cells to collect (lr_check --lr)")
    ap.add_argument("--val", default="140-159", help="the cells' validation sequences (lr_check --val 20)")
    ap.add_argument("--train-pairs", default="0-29", help="training sequences scoring the plain cells")
    args = ap.parse_args()

    from distill.kitti.sequences import parse_sequences
    from distill.labels.kitti_png import read_flow_png
    from distill.labels.store import LabelStore
    from distill.machine import machine
    from experiments.lr_check.lr_check import checked_cells

    val, train = parse_sequences(args.val), parse_sequences(args.train_pairs)
    labels = args.out / "labels" / "proxies"
    store = LabelStore(labels)
    runs = []
    for cell in checked_cells(args.out, args.preset, args.root):
        if cell["row"] not in ("gt", "px") or cell["lr0"] != args.lr or cell["init"]:
            continue  # another row's, rate's or start's check, not one of these probes
        folder = args.out / "lr_check" / cell["row"] / cell["folder"]
        run = {k: cell[k] for k in ("row", "probe", "seed", "command", "folder", "final_scores", "convergence",
                                    "seconds", "curve")}
        run["flow_errors"] = flow_errors(lambda q, d=folder / "pred" / "flow": read_flow_png(d / f"{q:06d}_10.png")[0],
                                         args.root, val)
        if cell["probe"] is None and cell["seed"] == 0:
            run["student_on_training_pairs"] = student_scores(folder / "final.pt", args.root, train)
        runs.append(run)
    print(json.dumps({"what": "cells of preset " + args.preset + " validated on training sequences " + args.val
                      + " held out of them (experiments/lr_check/lr_check.py), plain and with each --probe",
                      "command": " ".join(sys.argv), "machine": machine(),
                      "proxies_on_validation": proxy_scores(labels, args.root, val),
                      "proxies_flow_errors_on_validation": flow_errors(
                          lambda q: store.read(f"kitti15/multiview/{q:06d}_10").flow, args.root, val),
                      "proxies_on_training_pairs": proxy_scores(labels, args.root, train), "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
