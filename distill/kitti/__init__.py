"""KITTI 2015 discovery and splits (docs/design.md "Splits"; docs/discovery.md).

    d = discover("/data/kitti")                # every split, every problem, nothing decoded
    samples = list_samples(root, "multiview", parse_sequences("0-159"))

Problems never raise: they are recorded on the sample they affect (``Sample.problems``, empty =
usable) or on the split folder (``Discovery.split_problems``). Only a root that holds no split at all
raises DataError.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from distill.kitti.layout import locate
from distill.kitti.model import GT_FOLDERS, REQUIRED_GT, SPLITS, Discovery, Sample, sample_id
from distill.kitti.samples import build_split
from distill.kitti.scan import Checker
from distill.kitti.sequences import check_selection, parse_sequences
from distill.labels.errors import ConfigError, DataError

__all__ = ["GT_FOLDERS", "REQUIRED_GT", "SPLITS", "Discovery", "Sample", "check_sequences", "discover",
           "list_samples", "parse_sequences", "past_the_end", "sample_id"]


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ConfigError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")


def discover(root: str | Path, splits: Sequence[str] | None = None, data: bool = False) -> Discovery:
    """List every split under ``root`` (or only ``splits``), reading PNG headers only, or with ``data`` each PNG's
    image data too (its CRCs and inflated size: a corrupt file is a problem of its sample).

    Raises DataError if ``root`` is missing or holds no KITTI split; ConfigError for an unknown split name.
    """
    for s in splits or ():
        _check_split(s)
    root = Path(root).expanduser().resolve()
    layout, sources, info = locate(root)
    order = {name: i for i, name in enumerate(SPLITS)}
    sources = sorted(sources, key=lambda s: order[s.split])
    checker = Checker(root, data)
    if data:
        checker.prefetch_data(sorted(root.rglob("*.png")))
    found: dict[str, list[Sample]] = {}
    dirs: dict[str, Path] = {}
    problems: dict[str, list[str]] = {}
    for src in sources:
        if splits is not None and src.split not in splits:
            continue
        found[src.split], split_problems = build_split(src, checker)
        dirs[src.split] = src.dir
        if split_problems:
            problems[src.split] = split_problems
    return Discovery(root, layout, found, dirs, problems, tuple(info))


def list_samples(root: str | Path, split: str, sequences: Sequence[int] | None = None,
                 usable_only: bool = True) -> list[Sample]:
    """The samples of one split, optionally only ``sequences``, by default only the usable ones.

    Raises ConfigError for an unknown split, DataError if the root does not hold that split.
    Requested sequences that the tree lacks are simply absent from the result.
    """
    _check_split(split)
    d = discover(root, splits=[split])
    if split not in d.splits:
        held = ", ".join(s.split for s in locate(d.root)[1]) or "none"
        raise DataError(d.root, f"holds no {split} split (found: {held})")
    wanted = None if sequences is None else set(sequences)
    return [s for s in d.splits[split]
            if (wanted is None or s.seq in wanted) and (not usable_only or not s.problems)]


def past_the_end(listed: Sequence[Sample]) -> set[str]:
    """Ids of the multiview pairs after the last frame a sequence holds (a short sequence, which `distill splits`
    reports): commands skip them. A gap or a missing/broken file inside the sequence makes its pairs fail, naming
    the file, and so does a missing frame of the one pair of the training and testing splits."""
    last: dict[int, int] = {}
    listed = [s for s in listed if s.split.startswith("multiview")]
    for s in listed:
        for t, p in ((s.t, s.l1), (s.t, s.r1), (s.t + 1, s.l2), (s.t + 1, s.r2)):
            if Path(p).exists():
                last[s.seq] = max(last.get(s.seq, -1), t)
    return {s.sample_id for s in listed if s.t + 1 > last.get(s.seq, -1)}


def check_sequences(root: str | Path, split: str, sequences: Sequence[int], arg: str = "--sequences") -> None:
    """ConfigError naming ``arg`` when ``sequences`` asks for sequences that ``split`` of ``root`` lacks."""
    held = {s.seq for s in list_samples(root, split, usable_only=False)}
    check_selection(sequences, held, arg, f"the {split} split of {root}")
