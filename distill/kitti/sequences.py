"""Sequence selections: ``--sequences 0-159``, ``160-199``, ``1,4,7-9``."""

from __future__ import annotations

import re

from manifests.errors import ConfigError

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
