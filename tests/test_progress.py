"""distill.progress: a bar on a terminal only, counting what it is told."""

from __future__ import annotations

import io
import sys

from distill import progress as pg


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_quiet_off_a_terminal_and_when_asked(monkeypatch):
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    assert not pg.shown()
    with pg.progress("x", 10) as advance:
        advance(3)
    with pg.counter("x") as update:
        update(2, 5)
    assert sys.stderr.getvalue() == ""
    monkeypatch.setattr(sys, "stderr", _Tty())
    assert pg.shown() and not pg.shown(quiet=True) and not pg.shown(total=0)


def test_on_a_terminal_the_bar_counts_rate_and_total(monkeypatch):
    tty = _Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    with pg.counter("eval", "images") as update:
        for done in (1, 2, 5):
            update(done, 5)
    out = tty.getvalue()
    assert "eval" in out and "5/5" in out and "images/s" in out and "ETA" in out
