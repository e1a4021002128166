"""The shipped students by name: which one to start from, and when to take another.

Each entry names one record beside this file (``<record>.json`` + its ``.pt``); the record's name (also its
recipe, ``distill reproduce pretrain --student <record>``) resolves as well, so the names in committed results
and presets keep working. All five are the tiny DWARF variant at 320×128, pre-trained on the synthetic tree of
``distill.reproduce.presets.PRETRAIN_TREE``; their held-out scores are in their records (``distill student list``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Entry:
    name: str  # the name to ask for (--init, --checkpoint, distill.load_student)
    record: str  # <record>.json / <record>.pt in this folder; the recipe's name too
    when: str  # one line: when to use it


DEFAULT = "tiny-synthetic"

CATALOG: tuple[Entry, ...] = (
    Entry("tiny-synthetic", "tiny-synth320-long",
          "start here (the start of `distill demo`): taught to match on translations, then trained on dense "
          "synthetic GT until its learning curve met the convergence rule"),
    Entry("tiny-synth320-match", "tiny-synth320-match",
          "to reproduce the cpu presets' tables, which start from it: the default's recipe with half the steps "
          "(not converged)"),
    Entry("tiny-synth320-frame", "tiny-synth320-frame",
          "to reproduce the cpu-frame preset, which starts from it: trained from scratch on whole frames "
          "(no matching stage), it reads L1 alone"),
    Entry("tiny-synth320", "tiny-synth320",
          "to reproduce the cpu-crop256 preset, which starts from it: random 256×64 crops, far weaker at the "
          "image border"),
    Entry("tiny-translations", "tiny-translations",
          "as a FlyingChairs stand-in (the cpu-translations presets): it matches pure translations but never "
          "saw a street scene"),
)
