"""Sequence selections: ``--sequences 0-159``, ``160-199``, ``1,4,7-9``."""

from __future__ import annotations

import re

from distill.labels.errors import ConfigError

MAX_SEQ = 999_999  # sample ids hold six digits
_PART = re.compile(r"^(\d+)(?:-(\d+))?$")


def parse_sequences(text: str) -> tuple[int, ...]:
    """Parse a sequence selection into sorted, unique sequence numbers.

    Comma-separated parts, each ``N`` or an inclusive range ``A-B`` (A ≤ B); spaces around parts are
    allowed. ``"1,4,7-9"`` → ``(1, 4, 7, 8, 9)``. Raises ConfigError (exit 2) when malformed.
    """
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"--sequences: empty selection {text!r} (expected e.g. '0-159' or '1,4,7-9')")
    out: set[int] = set()
    for part in text.split(","):
        m = _PART.match(part.strip())
        if m is None:
            raise ConfigError(
                f"--sequences: cannot parse {part.strip()!r} in {text!r} (expected N or A-B, e.g. '0-159')"
            )
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise ConfigError(f"--sequences: range {part.strip()!r} runs backwards ({lo} > {hi})")
        if hi > MAX_SEQ:
            raise ConfigError(f"--sequences: {hi} exceeds the largest sequence number {MAX_SEQ}")
        out.update(range(lo, hi + 1))
    return tuple(sorted(out))


def format_sequences(seqs) -> str:
    """``(0, 1, 2, 5, 7, 8)`` → ``"0-2,5,7-8"`` (the inverse of :func:`parse_sequences`); "none" when empty."""
    seqs, out, i = sorted(set(seqs)), [], 0
    while i < len(seqs):
        j = i
        while j + 1 < len(seqs) and seqs[j + 1] == seqs[j] + 1:
            j += 1
        out.append(f"{seqs[i]}" if i == j else f"{seqs[i]}-{seqs[j]}")
        i = j + 1
    return ",".join(out) or "none"


def check_selection(selected, held, arg: str, where: str) -> None:
    """ConfigError naming ``arg`` when ``selected`` asks for sequences that ``held`` lacks.

    ``held``: the sequences ``where`` (e.g. "the multiview split of ROOT") has. A selection reaching past the
    tree would otherwise run on fewer sequences than asked, or on none, and still exit 0.
    """
    missing = sorted(set(selected) - set(held))
    if missing:
        raise ConfigError(f"{arg} {format_sequences(selected)}: {where} has no sequence {format_sequences(missing)} "
                          f"(it has {format_sequences(held)})")
