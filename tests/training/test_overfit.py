"""The whole training path memorises one sample (experiments/overfit/overfit.py's ``one`` case, its bar asserted).

generate --teacher gt → shards + manifest → distill train (plan, DataLoader worker, loss, Adam, LR schedule) →
exported weights → predict on the un-augmented sample. A bug anywhere on that path (a label misaligned with its
image, a wrong sign or unit, the loss on the wrong channels, an LR never applied) keeps the errors high.
The ``four`` and ``one-augmented`` cases take minutes; their figures are in docs/training.md.
"""

from __future__ import annotations

import pytest


@pytest.mark.slow
def test_training_path_memorises_one_sample(tmp_path, one_thread):
    from experiments.overfit.overfit import CASES, run_case

    r = run_case(CASES["one"], tmp_path)
    before, after = r["before"], r["after"]
    assert before["d1"] > 2.0 and before["flow"] > 2.0, before  # the untrained student is far off
    assert after["d1"] <= 0.5 and after["d2"] <= 0.5, after  # measured 0.09 / 0.10 px
    assert after["flow"] <= 1.0, after  # measured 0.38 px
    assert after["D1-all"] <= 1.0 and after["D2-all"] <= 1.0 and after["Fl-all"] <= 5.0, after  # devkit outliers
    assert r["passes"]
