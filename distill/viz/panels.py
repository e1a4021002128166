"""Panels for one sample: images, flow, disparities and the devkit's error maps, from files or a manifest.

Each function returns a list of (title, H×W×3 uint8 RGB) tiles; ``distill.viz.colors.panel`` lays them out.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distill.labels.errors import DataError
from distill.labels.kitti_png import read_disp_png, read_flow_png, read_image
from distill.labels.tree import image_path
from distill.metrics.interpolate import interpolate_disparity, interpolate_flow
from distill.viz.colors import disp_error_image, disp_to_color, flow_error_image, flow_to_color

Tiles = list[tuple[str, np.ndarray]]
_COMPONENTS = (  # (pred folder, GT prefix, label)
    ("disp_0", "disp", "0", "D1"),
    ("disp_1", "disp", "1", "D2"),
    ("flow", "flow", "", "Fl"),
)


def _gt_pair(gt_dir: Path, folder: str, name: str):
    p = gt_dir / folder / name
    if not p.is_file():
        return None
    return (read_flow_png if folder.startswith("flow") else read_disp_png)(p)


def tiles_from_files(gt_dir: str | Path | None, seq: int, pred_dir: str | Path | None = None) -> Tiles:
    """Tiles for KITTI sequence ``seq`` (pair 10 → 11): images and GT from ``gt_dir``, estimates and
    their error maps from ``pred_dir`` (submission layout) when given. Absent files are left out;
    unreadable ones raise DataError naming the file. Colour scales follow the GT (as the devkit's)."""
    name = f"{seq:06d}_10.png"
    tiles: Tiles = []
    gt_dir = Path(gt_dir) if gt_dir is not None else None
    pred_dir = Path(pred_dir) if pred_dir is not None else None
    if gt_dir is not None:
        for t in ("10", "11"):
            p = gt_dir / "image_2" / f"{seq:06d}_{t}.png"
            if p.is_file():
                tiles.append((f"L{1 if t == '10' else 2} image_2/{p.name}", read_image(p)))
    for pred_folder, kind, idx, label in _COMPONENTS:
        occ = noc = None
        if gt_dir is not None:
            occ = _gt_pair(gt_dir, f"{kind}_occ{'_' + idx if idx else ''}", name)
            noc = _gt_pair(gt_dir, f"{kind}_noc{'_' + idx if idx else ''}", name)
        scale = None
        if occ is not None:
            vals, valid = occ
            if kind == "flow":
                mags = np.linalg.norm(vals[valid], axis=-1)
                scale = float(mags.max()) if mags.size else None
                tiles.append((f"{label} GT (flow_occ)", flow_to_color(vals, scale, valid)))
            else:
                scale = float(vals[valid].max()) if valid.any() else None
                tiles.append((f"{label} GT (disp_occ_{idx})", disp_to_color(vals, valid, scale)))
        p = pred_dir / pred_folder / name if pred_dir is not None else None
        if p is None or not p.is_file():
            continue
        if kind == "flow":
            est, est_valid = read_flow_png(p)
            ipol, _ = interpolate_flow(est, est_valid)
            tiles.append((f"{label} estimate (interpolated)", flow_to_color(ipol, scale)))
        else:
            est, est_valid = read_disp_png(p)
            ipol = interpolate_disparity(est, est_valid)
            tiles.append((f"{label} estimate (interpolated)", disp_to_color(ipol, None, scale)))
        if occ is not None:
            if occ[0].shape != est.shape:
                raise DataError(p, f"shape {est.shape[:2]} differs from the GT's {occ[0].shape[:2]}")
            fn = flow_error_image if kind == "flow" else disp_error_image
            tiles.append((f"{label} error (devkit log colours)",
                          fn(ipol, occ[0], occ[1], noc[1] if noc is not None else None)))
    if not tiles:
        raise DataError(pred_dir or gt_dir or Path("."), f"nothing to show for sequence {seq:06d}")
    return tiles


def tiles_from_labels(labels_dir: str | Path, sample_id: str) -> Tiles:
    """Tiles for one manifest row: stored images (or the input files the row names), d1, d2 and flow."""
    from distill.labels.store import LabelStore

    store = LabelStore(labels_dir)
    row = store.row(sample_id)
    labels = store.read(sample_id)
    tiles: Tiles = []
    try:
        images = store.read_images(sample_id)
    except KeyError:
        paths = {k: image_path(row, k) for k in ("l1", "l2") if row.get(k)}  # relative to kitti_root (schema 3)
        images = {k: read_image(p) for k, p in paths.items() if p.is_file()}
    for k in ("l1", "l2"):
        if k in images:
            tiles.append((k.upper(), images[k]))
    src = row.get("source", "?")
    for c, label in (("d1", "D1"), ("d2", "D2")):
        if getattr(labels, c) is not None:
            tiles.append((f"{label} ({src})", disp_to_color(labels.get(c), labels.valid.get(c))))
    if labels.flow is not None:
        tiles.append((f"Fl ({src})", flow_to_color(labels.flow, None, labels.valid.get("flow"))))
    return tiles
