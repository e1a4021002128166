"""Evaluate a folder of predictions in the KITTI submission layout against a KITTI GT folder.

``pred_dir/{disp_0,disp_1,flow}/<seq:06d>_10.png`` against ``gt_dir/{disp_noc_0,...,flow_occ}/<seq:06d>_10.png``
(``gt_dir`` is ``data_scene_flow/training``). Unlike the devkit, any subset of sequence ids works (the devkit
demands exactly 000000..000199), and a folder that is absent is skipped instead of ending the run; every
file that *is* needed must exist, be a 16-bit PNG with the right channels, and have the GT's size.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from distill.labels.atomic import write_text_atomic
from distill.labels.errors import DataError
from distill.labels.gt import NOC_FOLDERS, OCC_FOLDERS
from distill.labels.kitti_png import png_size, read_disp_png, read_flow_png, read_obj_map
from distill.metrics.counts import METRICS, Counts, devkit_accumulate, devkit_rates, format_stats_line
from distill.metrics.outliers import EpeSum, evaluate_sample_detailed

PRED_FOLDERS = ("disp_0", "disp_1", "flow")
# prediction folder -> its GT folders (noc, occ)
GT_FOLDERS = {p: (NOC_FOLDERS[c], OCC_FOLDERS[c]) for p, c in zip(PRED_FOLDERS, ("d1", "d2", "flow"), strict=True)}
_NAME = re.compile(r"^(\d{6})_10\.png$")
_SCORE_NAMES = {  # devkit metric -> leaderboard name (EvalResult.scores)
    "disp_noc_0": "D1-noc", "disp_occ_0": "D1-all", "disp_noc_1": "D2-noc", "disp_occ_1": "D2-all",
    "flow_noc": "Fl-noc", "flow_occ": "Fl-all", "scene_flow_noc": "SF-noc", "scene_flow_occ": "SF-all",
}  # fmt: skip


@dataclass(frozen=True)
class EvalResult:
    """Counts per image and pooled, for every metric that could be computed.

    per_image: sequence id -> metric -> Counts, in ascending sequence order (the devkit's order).
    epe_per_image: sequence id -> GT folder name -> EpeSum (interpolated estimate, GT-valid pixels).
    """

    gt_dir: Path
    pred_dir: Path
    sequences: tuple[int, ...]
    evaluated: tuple[str, ...]  # prediction folders found
    skipped: tuple[str, ...]  # prediction folders absent
    metrics: tuple[str, ...]
    obj_map_dir: Path | None
    per_image: dict[int, dict[str, Counts]] = field(repr=False)
    epe_per_image: dict[int, dict[str, EpeSum]] = field(repr=False)
    notes: tuple[str, ...] = ()

    @property
    def pooled(self) -> dict[str, Counts]:
        """metric -> Counts summed over every image (exact integers)."""
        return {m: sum((self.per_image[s][m] for s in self.sequences), Counts()) for m in self.metrics}

    def rates(self, metric: str) -> dict[str, float]:
        """The 7 devkit numbers of ``metric`` exactly as the official binary computes them (float32 sums)."""
        return devkit_rates(self.per_image[s][metric] for s in self.sequences)

    def epe(self, name: str) -> float:
        """Pixel-weighted EPE (px) of a GT folder's metric (disp_occ_0, flow_noc, ...) over all images."""
        return sum((self.epe_per_image[s][name] for s in self.sequences), EpeSum()).mean

    def scores(self) -> dict[str, float]:
        """The leaderboard's outlier rates in % of the GT pixels: D1-all, D1-noc, D2-…, Fl-…, SF-all, SF-noc.

        "all" scores against the occ GT, "noc" against the non-occluded GT; the keys are those of training's
        validation (RUN/val.jsonl), the values the "all" column of ``distill eval`` × 100. Metrics that could
        not be computed (a folder or GT absent) are left out.
        """
        return {_SCORE_NAMES[m]: 100.0 * self.rates(m)["all"] for m in self.metrics}

    def to_dict(self) -> dict:
        pooled = self.pooled
        return {
            "gt": str(self.gt_dir),
            "pred": str(self.pred_dir),
            "obj_map": str(self.obj_map_dir) if self.obj_map_dir else None,
            "sequences": list(self.sequences),
            "evaluated": list(self.evaluated),
            "skipped": list(self.skipped),
            "notes": list(self.notes),
            "metrics": {
                m: {
                    "rates": self.rates(m),
                    "counts": pooled[m].to_dict(),
                    "devkit_float32_counts": [float(x) for x in devkit_accumulate(
                        self.per_image[s][m] for s in self.sequences)],
                    **({"epe": self.epe(m)} if not m.startswith("scene_flow") else {}),
                }
                for m in self.metrics
            },
            "per_image": {
                f"{s:06d}": {m: c.to_dict() for m, c in self.per_image[s].items()} for s in self.sequences
            },
        }


def _list_sequences(folder: Path) -> set[int]:
    return {int(m.group(1)) for p in folder.iterdir() if (m := _NAME.match(p.name))}


def _check_size(path: Path, want: tuple[int, int], what: str) -> None:
    got = png_size(path)
    if got != want:
        raise DataError(path, f"size {got[0]}x{got[1]} differs from the GT's {want[0]}x{want[1]} ({what})")


def _plan(gt_dir: Path, pred_dir: Path, sequences: Sequence[int] | None) -> tuple[list[str], list[int], dict]:
    if not pred_dir.is_dir():
        raise DataError(pred_dir, "prediction folder is missing")
    if not gt_dir.is_dir():
        raise DataError(gt_dir, "GT folder is missing")
    present = [f for f in PRED_FOLDERS if (pred_dir / f).is_dir()]
    if not present:
        raise DataError(pred_dir, "holds none of disp_0/, disp_1/, flow/ (KITTI submission layout)")
    found = {f: _list_sequences(pred_dir / f) for f in present}
    seqs = sorted(set().union(*found.values())) if sequences is None else sorted(set(sequences))
    if not seqs:
        raise DataError(pred_dir, "no <seq>_10.png files in " + ", ".join(f"{f}/" for f in present))
    for f in present:
        for s in seqs:
            if s not in found[f]:
                raise DataError(pred_dir / f / f"{s:06d}_10.png", "file is missing")
    gt_present = {}
    for f in present:
        kinds = [g for g in GT_FOLDERS[f] if (gt_dir / g).is_dir()]
        if not kinds:
            raise DataError(gt_dir / GT_FOLDERS[f][1], f"GT folder is missing (needed to score {f}/)")
        gt_present[f] = kinds
    return present, seqs, gt_present


def _load_image(gt_dir, pred_dir, obj_dir, seq, present, gt_present):
    name = f"{seq:06d}_10.png"
    gt_paths = [gt_dir / g / name for f in present for g in gt_present[f]]
    size = png_size(gt_paths[0])
    for p in gt_paths[1:]:
        _check_size(p, size, f"GT maps of {name} must agree")
    gt, pred = {}, {}
    for f in present:
        p = pred_dir / f / name
        _check_size(p, size, "prediction")
        reader = read_flow_png if f == "flow" else read_disp_png
        pred[f] = reader(p)
        for g in gt_present[f]:
            gt[g] = reader(gt_dir / g / name)
    obj = None
    if obj_dir is not None:
        p = obj_dir / name
        _check_size(p, size, "obj_map")
        obj = read_obj_map(p)
    return evaluate_sample_detailed(gt, pred, obj)


def evaluate_dirs(
    gt_dir: str | Path,
    pred_dir: str | Path,
    obj_map_dir: str | Path | None = None,
    *,
    sequences: Sequence[int] | None = None,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> EvalResult:
    """Devkit evaluation of a submission folder.

    Args:
        gt_dir: ``.../data_scene_flow/training`` (disp_noc_0/, ..., flow_occ/).
        pred_dir: holds any of disp_0/, disp_1/, flow/ with ``<seq:06d>_10.png``.
        obj_map_dir: folder of obj_map PNGs; None = every pixel background.
        sequences: ids to score (default: every id found in the prediction folders).
        workers: threads decoding PNGs and scoring (default min(4, cpu_count)).
        progress: called with (done, total) after each image.
    Raises:
        DataError naming the file: missing, not a 16-bit PNG of the right channels, or a size other than the GT's.
    """
    gt_dir, pred_dir = Path(gt_dir), Path(pred_dir)
    obj_dir = Path(obj_map_dir) if obj_map_dir is not None else None
    if obj_dir is not None and not obj_dir.is_dir():
        raise DataError(obj_dir, "obj_map folder is missing")
    present, seqs, gt_present = _plan(gt_dir, pred_dir, sequences)
    notes = []
    if obj_dir is None:
        notes.append("no obj_map: every pixel counts as background (fg columns are empty)")
    for f in present:
        missing = [g for g in GT_FOLDERS[f] if g not in gt_present[f]]
        if missing:
            notes.append(f"GT {', '.join(missing)} absent: not scored")
    if len(present) < 3:
        notes.append("scene flow needs disp_0/, disp_1/ and flow/: not scored")

    workers = workers or min(4, os.cpu_count() or 1)
    per_image: dict[int, dict[str, Counts]] = {}
    epe: dict[int, dict[str, EpeSum]] = {}
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(_load_image, gt_dir, pred_dir, obj_dir, s, present, gt_present) for s in seqs]
        for i, (s, fut) in enumerate(zip(seqs, futures, strict=True)):
            per_image[s], epe[s] = fut.result()
            if progress:
                progress(i + 1, len(seqs))
    metrics = tuple(m for m in METRICS if all(m in per_image[s] for s in seqs))
    return EvalResult(
        gt_dir=gt_dir,
        pred_dir=pred_dir,
        sequences=tuple(seqs),
        evaluated=tuple(present),
        skipped=tuple(f for f in PRED_FOLDERS if f not in present),
        metrics=metrics,
        obj_map_dir=obj_dir,
        per_image=per_image,
        epe_per_image=epe,
        notes=tuple(notes),
    )


def write_stats(result: EvalResult, out_dir: str | Path) -> list[Path]:
    """Write ``stats_<metric>.txt`` in the devkit's format for every computed metric (temp name, then rename)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for m in result.metrics:
        path = out_dir / f"stats_{m}.txt"
        write_text_atomic(path, format_stats_line(result.rates(m)))
        written.append(path)
    return written
