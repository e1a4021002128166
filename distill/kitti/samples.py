"""Build the samples of one split from its folder listings, recording every problem on the sample it hurts."""

from __future__ import annotations

import os
from pathlib import Path

from distill.kitti.layout import PAIR_TS, SplitSource
from distill.kitti.model import GT_FOLDERS, GT_PAIR, REQUIRED_GT, Sample, sample_id
from distill.kitti.scan import Checker, FolderScan, kind_of, scan_folder
from distill.labels.calib import read_calib_cam_to_cam
from distill.labels.errors import DataError

IMAGE_DIRS = ("image_2", "image_3")
# Folders KITTI ships beside the images; anything else in a split folder is a stray name.
KNOWN_SUBDIRS = frozenset(IMAGE_DIRS) | frozenset(GT_FOLDERS) | {
    "viz_flow_occ", "viz_flow_occ_dilate_1", "calib_cam_to_cam", "calib_imu_to_velo", "calib_velo_to_cam"}


def _stray_entries(src: SplitSource, checker: Checker) -> list[str]:
    out = []
    with os.scandir(src.dir) as it:
        for e in sorted(it, key=lambda e: e.name):
            if e.name.startswith(".") or (e.is_dir() and e.name in KNOWN_SUBDIRS):
                continue
            kind = "folder" if e.is_dir() else "file"
            out.append(f"{checker.rel(Path(e.path))}{'/' if e.is_dir() else ''}: stray {kind} in the split folder")
    return out


def _missing_frames(seq: int, images: dict[str, FolderScan], frames: range) -> str | None:
    parts = []
    for d, scan in images.items():
        gone = [f"{f:02d}" for f in frames if (seq, f) not in scan.files]
        if gone:
            parts.append(f"{d} {', '.join(gone)}")
    return f"sequence {seq:06d} is missing frames: {'; '.join(parts)}" if parts else None


def _file_problem(
    checker: Checker, scan: FolderScan, seq: int, frame: int, kind: str, ref: tuple[int, int] | None,
    ref_path: Path | None,
) -> tuple[Path, tuple[int, int] | None, str | None]:
    """(path, size, problem) of one expected file, checking its header and its size against the reference."""
    path = scan.path / f"{seq:06d}_{frame:02d}.png"
    if (seq, frame) not in scan.files:
        why = "missing" if scan.exists else f"missing (no {scan.path.name}/ folder)"
        return path, None, f"{checker.rel(path)}: {why}"
    size, problem = checker.check(path, kind)
    if problem is None and ref is not None and size != ref:
        problem = (f"{checker.rel(path)}: size {size[0]}×{size[1]} differs from "
                   f"{checker.rel(ref_path)} ({ref[0]}×{ref[1]})")
    return path, size, problem


def _seq_strays(scans: list[FolderScan], seq: int, t: int) -> list[str]:
    """Odd names starting with this sequence's id that concern frame t or t+1 (or no frame)."""
    return [f"{name}: stray name beside this sample's files (expected NNNNNN_FF.png)"
            for scan in scans for frame, name in scan.seq_strays.get(seq, [])
            if frame is None or frame in (t, t + 1)]


def build_split(src: SplitSource, checker: Checker) -> tuple[list[Sample], list[str]]:
    """All samples of one split (sorted by seq, t) and the problems of the split folder itself."""
    rel = Path(checker.rel(src.dir))
    problems = _stray_entries(src, checker)
    images = {d: scan_folder(src.dir / d, src.dir_frames, rel / d) for d in IMAGE_DIRS}
    is_pairs = src.pair_ts == PAIR_TS
    gts = {g: scan_folder(src.dir / g, frozenset({GT_PAIR}), rel / g) for g in GT_FOLDERS} if is_pairs else {}
    if src.synth_gt_dir is not None:
        srel = Path(checker.rel(src.synth_gt_dir))
        mv_frames = frozenset(src.pair_ts)
        gts = {g: scan_folder(src.synth_gt_dir / g, mv_frames, srel / g) for g in GT_FOLDERS}
    for d, scan in images.items():
        if not scan.exists:
            problems.append(f"{rel / d}/: folder missing")
    for g in REQUIRED_GT if src.gt_required else ():
        if not gts[g].exists:
            problems.append(f"{rel / g}/: GT folder missing")
    scans = [*images.values(), *gts.values()]
    for scan in scans:
        problems += scan.strays
    seqs = set().union(*(s.seqs() for s in scans), *(s.seq_strays.keys() for s in scans))
    if not is_pairs:
        frames = range(min(src.pair_ts), max(src.pair_ts) + 2)
        problems += [m for seq in sorted(seqs) if (m := _missing_frames(seq, images, frames))]
    samples = []
    for seq in sorted(seqs):
        calib = _calib(src, seq, checker, problems)
        for t in src.pair_ts:
            samples.append(_sample(src, seq, t, images, gts, calib, checker, scans))
    return samples, problems


def _calib(src: SplitSource, seq: int, checker: Checker, problems: list[str]) -> Path | None:
    if src.calib_dir is None:
        return None
    path = src.calib_dir / f"{seq:06d}.txt"
    if not path.is_file():
        problems.append(f"{checker.rel(path)}: missing (calib = None for sequence {seq:06d})")
        return None
    if (outside := checker.outside(path)) is not None:
        problems.append(f"{checker.rel(path)}: {outside}; calib = None for sequence {seq:06d}")
        return None
    if path.stat().st_size == 0:
        problems.append(f"{checker.rel(path)}: file is empty (0 bytes); calib = None for sequence {seq:06d}")
        return None
    try:  # parsed here, so that `distill splits` reports a garbage file rather than the first reader of it
        read_calib_cam_to_cam(path)
    except DataError as e:
        problems.append(f"{checker.rel(path)}: {e.problem}; calib = None for sequence {seq:06d}")
        return None
    return path


def _sample(src: SplitSource, seq: int, t: int, images: dict[str, FolderScan], gts: dict[str, FolderScan],
            calib: Path | None, checker: Checker, scans: list[FolderScan]) -> Sample:
    problems: list[str] = []
    ref: tuple[int, int] | None = None
    ref_path: Path | None = None
    paths = {}
    for name, d, frame in (("l1", "image_2", t), ("r1", "image_3", t), ("l2", "image_2", t + 1),
                           ("r2", "image_3", t + 1)):
        path, size, problem = _file_problem(checker, images[d], seq, frame, "image", ref, ref_path)
        paths[name] = path
        if problem:
            problems.append(problem)
        elif ref is None:
            ref, ref_path = size, path
    gt: dict[str, Path] = {}
    for g, scan in gts.items():
        required = src.gt_required and g in REQUIRED_GT
        # An optional GT folder that exists must hold every sample's file; a missing folder is only
        # a problem where the split needs it (obj_map is absent from every public copy of KITTI).
        if not scan.exists and not required:
            continue
        path, size, problem = _file_problem(checker, scan, seq, t, kind_of(g), ref, ref_path)
        if problem:
            problems.append(problem)
        else:
            gt[g] = path
    problems += _seq_strays(scans, seq, t)
    l1_size = None if any(p.startswith(checker.rel(paths["l1"]) + ":") for p in problems) else ref
    return Sample(sample_id(src.split, seq, t), src.split, seq, t, paths["l1"], paths["r1"], paths["l2"],
                  paths["r2"], gt, calib, l1_size, tuple(problems))
