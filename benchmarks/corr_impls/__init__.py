"""Every correlation implementation that was measured: the model's (distill.student.corr.IMPLS) and the
alternatives kept here for the benchmarks that compare them (alternatives.py; kernel.py + kernel.c, a C kernel
built at first use). ``IMPLS``: name -> fn(a, b, rx, ry) with the contract of distill.student.corr.correlation.

    .venv/bin/python benchmarks/corr_impls/bench_corr.py            # the layers alone, forward + backward
    .venv/bin/python benchmarks/corr_impls/bench_corr_in_model.py   # the student's forward with one forced
"""

from __future__ import annotations

from benchmarks.corr_impls.alternatives import corr_compiled, corr_grouped, corr_unfold
from benchmarks.corr_impls.kernel import corr_kernel
from distill.student.corr import IMPLS as MODEL_IMPLS
from distill.student.corr import correlation


def _model_impl(name: str):
    return lambda a, b, rx, ry: correlation(a, b, rx, ry, name)


IMPLS = {
    **{name: _model_impl(name) for name in MODEL_IMPLS},
    "unfold": corr_unfold,
    "grouped": corr_grouped,
    "compiled": corr_compiled,
    "kernel": corr_kernel,
}
