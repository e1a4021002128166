"""benchmarks/device_check.sh, the one prepared GPU script, checked where no GPU is: it must fit one device call,
and every benchmark it runs must import with only the device image's packages (it has torch, h5py, pyarrow,
opencv, typer, rich, safetensors, but not hdf5plugin, dask or crc32c: the GPU machine's image). GPU time
comes in short, rare slots: a missing import found there costs a whole slot."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "benchmarks" / "device_check.sh"
NOT_ON_DEVICE = ("hdf5plugin", "dask", "distributed", "crc32c")
CALL_LIMIT_S = 600  # the device tool's limit for one command

_BLOCK = """
import importlib.abc, importlib.util, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in {missing!r}:
            raise ImportError("not on the device: " + name)
sys.meta_path.insert(0, Block())
sys.path.insert(0, {repo!r})
for path in {paths!r}:
    spec = importlib.util.spec_from_file_location("bench", path)
    spec.loader.exec_module(importlib.util.module_from_spec(spec))
"""


def _steps() -> list[tuple[str, int, str]]:
    """(name, limit seconds, benchmark path) of every ``step`` line."""
    steps = re.findall(r"^step (\S+) (\d+) [^\n]*?(benchmarks/\S+\.py)", SCRIPT.read_text(), re.M)
    return [(n, int(s), p) for n, s, p in steps]


def test_steps_fit_one_device_call():
    steps = _steps()
    assert len(steps) >= 3 and any("bench_student.py" in p for *_, p in steps)
    assert sum(s for _, s, _ in steps) <= CALL_LIMIT_S - 60  # start-up, nvidia-smi and the copy back


def test_benchmarks_import_with_the_device_packages():
    paths = sorted({str(REPO / p) for *_, p in _steps()})
    code = _BLOCK.format(missing=NOT_ON_DEVICE, repo=str(REPO), paths=paths)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]


def test_a_failed_cuda_graph_capture_still_leaves_an_eager_figure(monkeypatch):
    spec = importlib.util.spec_from_file_location("bench_student", REPO / "benchmarks" / "bench_student.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)

    def fail(fn, imgs):
        raise RuntimeError("operation not permitted when stream is capturing")

    monkeypatch.setattr(bench, "_captured", fail)
    model = lambda *x: [sum(x)]  # noqa: E731  (stands in for DWARF: returns the pyramid, finest first)
    imgs = [torch.full((1, 1, 2, 2), float(i)) for i in range(4)]
    run = bench._runner(model, imgs, "fp32", "cuda", None, graphs=True)
    assert "not permitted when stream is capturing" in run.graph_error
    assert torch.equal(run(), torch.full((1, 1, 2, 2), 6.0))
