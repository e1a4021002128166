"""One sample to draw: its input images and, per quantity (D1, D2, Fl), the GT and an estimate, with the pair's
devkit metrics; read from a KITTI GT folder and predictions in the submission layout, or from a LABELS row.

The estimate of a prediction is the submission's map; that of a label set is the row's proxy with its validity.
Either is scored as ``distill.metrics.evaluate_sample`` scores it (missing pixels interpolated first).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from distill.kitti.layout import locate
from distill.kitti.model import GT_PAIR
from distill.labels.errors import ConfigError, DataError
from distill.labels.gt import NOC_FOLDERS, OCC_FOLDERS
from distill.labels.kitti_png import read_disp_png, read_flow_png, read_image
from distill.labels.tree import image_path
from distill.metrics import devkit_rates, evaluate_sample

# quantity name, labels component, submission folder, what it is
QUANTITIES = (
    ("D1", "d1", "disp_0", "disparity, first frame"),
    ("D2", "d2", "disp_1", "disparity of the first frame's pixels in the second frame"),
    ("Fl", "flow", "flow", "optical flow, first to second frame"),
)
# leaderboard name -> the devkit metric of evaluate_sample
METRICS = {"D1-all": "disp_occ_0", "D2-all": "disp_occ_1", "Fl-all": "flow_occ", "SF-all": "scene_flow_occ"}


@dataclass(frozen=True)
class Quantity:
    """One row: GT values and masks (occ = all GT, noc = non-occluded), an estimate and its validity (None: dense).

    Disparities are H×W px, flow H×W×2 (u, v) px; any of gt / est is None when absent.
    """

    name: str
    gt: np.ndarray | None = None
    gt_valid: np.ndarray | None = None
    noc_valid: np.ndarray | None = None
    est: np.ndarray | None = None
    est_valid: np.ndarray | None = None

    @property
    def is_flow(self) -> bool:
        return self.name == "Fl"


@dataclass(frozen=True)
class Sample:
    """What ``distill.viz.sample_figure`` draws. ``estimate``: "prediction" or "label (SOURCE)";
    ``metrics``: leaderboard name (D1-all, ...) -> outlier rate in % of this pair, for those computable."""

    title: str
    estimate: str
    quantities: tuple[Quantity, ...]
    images: dict[str, np.ndarray] = field(default_factory=dict)
    metrics: dict[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()


def pair_metrics(quantities: tuple[Quantity, ...]) -> dict[str, float]:
    """D1-all, D2-all, Fl-all, SF-all (% of the GT pixels) of one pair, as ``distill eval`` scores that image."""
    gt, pred = {}, {}
    for (_, comp, folder, _), q in zip(QUANTITIES, quantities, strict=True):
        if q.gt is not None:
            gt[OCC_FOLDERS[comp]] = (q.gt, q.gt_valid)
            if q.noc_valid is not None:
                gt[NOC_FOLDERS[comp]] = (q.gt, q.noc_valid)
        if q.est is not None:
            pred[folder] = (q.est, q.est_valid)
    if not gt or not pred:
        return {}
    counts = evaluate_sample(gt, pred)
    return {k: 100.0 * devkit_rates([counts[m]])["all"] for k, m in METRICS.items() if m in counts}


def _read_gt(gt_dir: Path, folder: str, name: str, flow: bool):
    p = gt_dir / folder / name
    if not p.is_file():
        return None, None
    return (read_flow_png if flow else read_disp_png)(p)


def _gt_quantity(gt_dir: Path | None, name: str, comp: str, png: str) -> Quantity:
    if gt_dir is None:
        return Quantity(name)
    flow = comp == "flow"
    gt, occ = _read_gt(gt_dir, OCC_FOLDERS[comp], png, flow)
    _, noc = _read_gt(gt_dir, NOC_FOLDERS[comp], png, flow)
    return Quantity(name, gt, occ, noc if gt is not None else None)


def _with_estimate(q: Quantity, est: np.ndarray, valid: np.ndarray | None, where: Path | str) -> Quantity:
    if q.gt is not None and est.shape[:2] != q.gt.shape[:2]:
        raise DataError(where, f"shape {est.shape[:2]} differs from the GT's {q.gt.shape[:2]}")
    return Quantity(q.name, q.gt, q.gt_valid, q.noc_valid, est, valid)


def _files_images(gt_dir: Path | None, seq: int) -> dict[str, np.ndarray]:
    out = {}
    if gt_dir is None:
        return out
    for key, folder, t in (("L1", "image_2", GT_PAIR), ("R1", "image_3", GT_PAIR), ("L2", "image_2", GT_PAIR + 1),
                           ("R2", "image_3", GT_PAIR + 1)):
        p = gt_dir / folder / f"{seq:06d}_{t:02d}.png"
        if p.is_file():
            out[key] = read_image(p)
    return out


def sample_from_files(gt_dir: str | Path | None, seq: int, pred_dir: str | Path | None = None) -> Sample:
    """KITTI sequence ``seq`` (pair 10 → 11): images and GT from ``gt_dir``, the estimate from ``pred_dir``.

    Absent files are left out; DataError names an unreadable file, one of the wrong size, or a sequence with nothing.
    """
    gt_dir = Path(gt_dir) if gt_dir is not None else None
    pred_dir = Path(pred_dir) if pred_dir is not None else None
    png = f"{seq:06d}_{GT_PAIR}.png"
    quantities = []
    for name, comp, folder, _ in QUANTITIES:
        q = _gt_quantity(gt_dir, name, comp, png)
        p = pred_dir / folder / png if pred_dir is not None else None
        if p is not None and p.is_file():
            est, valid = read_flow_png(p) if comp == "flow" else read_disp_png(p)
            q = _with_estimate(q, est, valid, p)
        quantities.append(q)
    quantities = tuple(quantities)
    if all(q.gt is None and q.est is None for q in quantities):
        raise DataError(pred_dir or gt_dir or Path("."), f"nothing to show for sequence {seq:06d}")
    where = " vs ".join(str(d) for d in (pred_dir, gt_dir) if d is not None)
    return Sample(f"sequence {seq:06d} (pair {GT_PAIR} → {GT_PAIR + 1}): {where}", "prediction", quantities,
                  _files_images(gt_dir, seq), pair_metrics(quantities))


def training_gt(root: str | Path) -> Path | None:
    """The GT folder (training split) of the KITTI tree ``root``, or None when it has none."""
    try:
        _, sources, _ = locate(Path(root))
    except DataError:
        return None
    return next((s.dir for s in sources if s.split == "training"), None)


def _label_images(store, row: dict, sample_id: str, tree: Path | None = None) -> dict[str, np.ndarray]:
    """The row's input images: from its shard where stored, else from ``tree`` (None: the recorded root), each path
    held inside that root (distill.labels.tree.image_path)."""
    try:
        images = store.read_images(sample_id)
    except KeyError:
        paths = {k: image_path(row, k, tree, store.root) for k in ("l1", "r1", "l2", "r2") if row.get(k)}
        images = {k: read_image(p) for k, p in paths.items() if p.is_file()}
    return {k.upper(): v for k, v in images.items()}


def sample_from_labels(labels_dir: str | Path, sample_id: str, gt_dir: str | Path | None = None,
                       tree: str | Path | None = None) -> Sample:
    """One LABELS row: its proxies (with their validity) as the estimate, against ``gt_dir``'s GT, or, when
    ``gt_dir`` is None, the GT of the tree the row was labelled from where that tree has it. ``tree``: the KITTI
    root to read the images from (None: the recorded one); it must hold the files the row was labelled from.

    KeyError for an unknown sample or one without labels; ConfigError when ``gt_dir`` is given for a sample that
    is not a training pair (only those have GT), or ``tree`` is another tree than the row's."""
    from distill.labels.store import LabelStore
    from distill.labels.tree import check_tree

    store = LabelStore(labels_dir)
    row = store.row(sample_id)
    if tree is not None:  # --root names the tree: its GT with another tree's images would be a contradiction
        check_tree([row], tree, labels_dir)
    labels = store.read(sample_id)
    split, seq, t = row.get("split"), row.get("seq"), row.get("t")
    has_pair_gt = split == "training" and seq is not None and t == GT_PAIR
    notes = []
    if gt_dir is not None and not has_pair_gt:
        raise ConfigError(f"{sample_id} is not a training pair {GT_PAIR} → {GT_PAIR + 1}: no GT to compare with "
                          f"(drop --gt / --root)")
    if gt_dir is None and has_pair_gt and row.get("kitti_root"):
        gt_dir = training_gt(row["kitti_root"])
        if gt_dir is None:
            notes.append(f"no GT: {row['kitti_root']}, the tree the row was labelled from, holds no training split "
                         f"(--root names another)")
    png = f"{int(seq):06d}_{GT_PAIR}.png" if seq is not None else ""
    quantities = []
    for name, comp, _, _ in QUANTITIES:
        q = _gt_quantity(Path(gt_dir) if gt_dir is not None and png else None, name, comp, png)
        if getattr(labels, comp) is not None:
            valid = labels.valid.get(comp)
            q = _with_estimate(q, labels.get(comp), valid, f"{labels_dir}: {sample_id} {comp}")
        quantities.append(q)
    quantities = tuple(quantities)
    title = f"{sample_id} ({row.get('source', '?')}, {labels_dir})"
    if gt_dir is not None:
        title += f" vs {gt_dir}"
    return Sample(title, f"label ({row.get('source', '?')})", quantities, _label_images(store, row, sample_id,
                  Path(tree) if tree is not None else None), pair_metrics(quantities), tuple(notes))
