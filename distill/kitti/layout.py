"""Which splits a root holds, and where each one's images, GT, calibration and synthetic GT live.

Two layouts (docs/discovery.md):
- ``kitti-zips``: ``data_scene_flow/{training,testing}`` (pair 10->11) and/or
  ``data_scene_flow_multiview/{training,testing}`` (frames 00..20), as the zips unpack into a folder of
  their own; calibration in ``<split>/calib_cam_to_cam`` or ``data_scene_flow_calib/<split>/calib_cam_to_cam``.
- ``unpacked``: ``training/`` (and ``testing/``) directly under the root, as ``data_scene_flow.zip``
  unpacks in place. Multiview frames are recognised there too: if ``image_2`` holds any frame other
  than 10 and 11, the folder is (also) the ``multiview`` split; it is the ``training`` split when it has a
  GT folder or holds only frames 10/11. Testing likewise, without GT.
Synthetic dense multiview GT (``distill synth``) sits in ``synthetic_gt_multiview/{training,testing}``.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from distill.kitti.model import GT_FOLDERS, GT_PAIR, MULTIVIEW_FRAMES
from distill.labels.errors import DataError, WrongKindError

ZIP_SCENE_FLOW = "data_scene_flow"
ZIP_MULTIVIEW = "data_scene_flow_multiview"
ZIP_CALIB = "data_scene_flow_calib"
SYNTH_GT = "synthetic_gt_multiview"
KNOWN_TOP = {ZIP_SCENE_FLOW, ZIP_MULTIVIEW, ZIP_CALIB, SYNTH_GT, "training", "testing"}
_FRAME = re.compile(r"^\d{6}_(\d{2})\.png$")
PAIR_TS = (GT_PAIR,)
MULTIVIEW_TS = tuple(range(MULTIVIEW_FRAMES - 1))


@dataclass(frozen=True)
class SplitSource:
    """Where one split is read from.

    ``pair_ts``: the t of each pair t -> t+1 per sequence; ``dir_frames``: every frame number that may
    appear in ``dir`` (the union over the splits that read it, so multiview frames are not strays of an
    unpacked training folder); ``gt_required``: the six GT folders must hold every sample's file.
    """

    split: str
    dir: Path
    pair_ts: tuple[int, ...]
    dir_frames: frozenset[int]
    gt_required: bool
    calib_dir: Path | None
    synth_gt_dir: Path | None


def _frames_in(folder: Path) -> set[int]:
    try:
        names = os.listdir(folder)
    except OSError:
        return set()
    return {int(m.group(1)) for n in names if (m := _FRAME.match(n))}


def _first_dir(*candidates: Path) -> Path | None:
    return next((c for c in candidates if c.is_dir()), None)


def _pairs_frames(ts: tuple[int, ...]) -> frozenset[int]:
    return frozenset(ts) | frozenset(t + 1 for t in ts)


def locate(root: Path) -> tuple[str, list[SplitSource], list[str]]:
    """Find the splits under ``root``. Returns (layout, sources, info lines).

    Raises DataError when ``root`` does not exist, WrongKindError (a usage error) when it is not a folder or holds
    no KITTI split at all.
    """
    if not root.is_dir():
        if not root.exists():
            raise DataError(root, "KITTI root folder does not exist")
        raise WrongKindError(root, "KITTI root is not a folder")
    info = [f"unrecognised top-level folder {p.name}/ (ignored)" for p in sorted(root.iterdir())
            if p.is_dir() and p.name not in KNOWN_TOP and not p.name.startswith(".")]
    sub = {"training": "training", "testing": "testing"}
    mv = {"training": "multiview", "testing": "multiview-testing"}
    sources: list[SplitSource] = []
    if (root / ZIP_SCENE_FLOW).is_dir() or (root / ZIP_MULTIVIEW).is_dir():
        layout = "kitti-zips"
        for part in ("training", "testing"):
            calib = _first_dir(root / ZIP_SCENE_FLOW / part / "calib_cam_to_cam",
                               root / ZIP_CALIB / part / "calib_cam_to_cam",
                               root / ZIP_MULTIVIEW / part / "calib_cam_to_cam")
            d = root / ZIP_SCENE_FLOW / part
            if d.is_dir():
                sources.append(SplitSource(sub[part], d, PAIR_TS, _pairs_frames(PAIR_TS), part == "training",
                                           calib, None))
            d = root / ZIP_MULTIVIEW / part
            if d.is_dir():
                mv_calib = _first_dir(d / "calib_cam_to_cam") or calib
                sources.append(SplitSource(mv[part], d, MULTIVIEW_TS, _pairs_frames(MULTIVIEW_TS), False,
                                           mv_calib, _first_dir(root / SYNTH_GT / part)))
        for name in ("training", "testing"):
            if (root / name).is_dir():
                info.append(f"top-level {name}/ ignored: the root holds {ZIP_SCENE_FLOW}/ or {ZIP_MULTIVIEW}/")
    else:
        layout = "unpacked"
        for part in ("training", "testing"):
            d = root / part
            if not d.is_dir():
                continue
            frames = _frames_in(d / "image_2") | _frames_in(d / "image_3")
            is_mv = bool(frames - {GT_PAIR, GT_PAIR + 1})
            has_gt = any((d / g).is_dir() for g in GT_FOLDERS)
            as_pairs = (part == "training" and has_gt) or not is_mv
            allowed = (_pairs_frames(MULTIVIEW_TS) if is_mv else frozenset()) | _pairs_frames(PAIR_TS)
            calib = _first_dir(d / "calib_cam_to_cam", root / ZIP_CALIB / part / "calib_cam_to_cam")
            if as_pairs:
                sources.append(SplitSource(sub[part], d, PAIR_TS, allowed, part == "training", calib, None))
            if is_mv:
                sources.append(SplitSource(mv[part], d, MULTIVIEW_TS, allowed, False, calib,
                                           _first_dir(root / SYNTH_GT / part)))
                info.append(f"{part}/ holds multiview frames: read as the {mv[part]} split")
    if not sources:
        raise WrongKindError(root, f"no KITTI split found: expected {ZIP_SCENE_FLOW}/, {ZIP_MULTIVIEW}/, "
                              "or training/ / testing/ directly under the root")
    for s in sources:
        if s.calib_dir is None:
            info.append(f"{s.split}: no calib_cam_to_cam/ found (samples have calib = None)")
    return layout, sources, info
