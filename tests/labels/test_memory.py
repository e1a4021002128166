"""distill.labels.memory: with the heap kept, a loop of few-MB arrays stops page-faulting (run in a fresh process)."""

from __future__ import annotations

import subprocess
import sys

CHILD = """
import resource, numpy as np
from distill.labels.memory import keep_freed_memory
ok = keep_freed_memory()
def faults(n=20):
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(n):
        a = np.ones((1024, 1024, 2), np.float32)  # 8 MB, written: every page touched
        b = a * 2
        del a, b
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / n
faults(2)
print(ok, faults())
"""


def test_kept_heap_stops_page_faults_on_repeated_arrays():
    r = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, check=True)
    ok, per_iter = r.stdout.split()
    assert ok == "True"
    assert float(per_iter) < 50  # without it: ~4,000 faults per iteration (2 × 8 MB fresh mmaps)
