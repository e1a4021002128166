"""Nothing executes code from a data file: checkpoints load weights-only, the dask cluster listens on loopback,
and the packages never eval/exec/unpickle (an AST scan)."""

from __future__ import annotations

import ast
import pickle
from pathlib import Path

import pytest

from distill.labels.errors import DataError
from tests.reliability.figures import record

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("distill",)


class _Boom:
    """Unpickling this runs ``open(marker, "w")`` (a stand-in for any code)."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_a_pickle_that_runs_code_is_refused_and_does_not_run(tmp_path):
    import torch

    from distill.student.checkpoint import load_checkpoint
    from distill.training.loop import read_state

    marker = tmp_path / "pwned"
    bad = tmp_path / "evil.pt"
    torch.save({"format": "distill-dwarf-checkpoint", "version": 1, "x": _Boom(str(marker))}, bad)
    with pytest.raises(DataError, match="evil.pt"):
        load_checkpoint(bad)
    assert not marker.exists()
    plain = tmp_path / "evil.pkl"
    plain.write_bytes(pickle.dumps(_Boom(str(marker))))
    with pytest.raises(DataError):
        load_checkpoint(plain)
    with pytest.raises(DataError, match="evil.pt"):
        read_state(bad)  # the trainer's resume state: the same weights-only reader
    assert not marker.exists()
    record("security")


def _http_sockets(dask_scheduler) -> list:
    server = getattr(dask_scheduler, "http_server", None)
    return [tuple(s.getsockname()[:2]) for s in getattr(server, "_sockets", {}).values()]


def test_local_cluster_listens_on_loopback_only():
    from distill.generate.engine import _client
    from distill.generate.plan import GenerateConfig

    cfg = GenerateConfig(root=Path("."), split="multiview", teacher="gt", out=Path("."), workers=1)
    with _client(cfg) as client:
        info = client.scheduler_info()
        addrs = [client.scheduler.address, *info["workers"]]
        assert all(a.startswith("tcp://127.0.0.1:") for a in addrs), addrs
        http = client.run_on_scheduler(_http_sockets)  # the dashboard, if one runs, and any other HTTP service
        assert all(host == "127.0.0.1" for host, _ in http), http
        assert client.dashboard_link is None or client.dashboard_link.startswith("http://127.0.0.1:")
    record("security")


def _bad_calls(tree: ast.AST) -> list[str]:
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
        owner = f.value.id if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) else ""
        kw = {k.arg: k.value for k in node.keywords}
        if isinstance(f, ast.Name) and name in ("eval", "exec", "__import__"):
            out.append(f"{name}()")
        elif owner in ("pickle", "cPickle", "dill", "marshal", "shelve") and name in ("load", "loads", "open"):
            out.append(f"{owner}.{name}()")
        elif owner == "yaml" and name in ("load", "unsafe_load", "full_load"):
            out.append(f"yaml.{name}()")
        elif owner == "torch" and name == "load":
            wo = kw.get("weights_only")
            if not (isinstance(wo, ast.Constant) and wo.value is True):
                out.append("torch.load() without weights_only=True")
        elif name == "load" and owner in ("np", "numpy"):
            ap = kw.get("allow_pickle")
            if ap is not None and not (isinstance(ap, ast.Constant) and ap.value is False):
                out.append("np.load(allow_pickle=...)")
    return out


def test_no_package_evals_execs_or_unpickles():
    found, scanned = [], 0
    for pkg in PACKAGES:
        for p in sorted((REPO / pkg).rglob("*.py")):
            scanned += 1
            for what in _bad_calls(ast.parse(p.read_text(), str(p))):
                found.append(f"{p.relative_to(REPO)}: {what}")
    assert not found, found
    assert scanned > 150, f"scanned {scanned} files: the package list names no package"
    # the scan itself finds what it looks for
    probe = "import pickle, torch\npickle.loads(b'')\ntorch.load('x')\neval('1')\ntorch.load('y', weights_only=True)\n"
    assert _bad_calls(ast.parse(probe)) == ["pickle.loads()", "torch.load() without weights_only=True", "eval()"]
    record("security")


def test_refused_pickle_message_is_ours_not_torchs(cli, tmp_path):
    """torch's text for a refused pickle suggests ``weights_only=False`` (running the file's code): every reader
    says our one line instead (predict, train --init, the resume state, the RAFT import)."""
    import torch

    from distill.student.checkpoint import UNPICKLING_REFUSED, load_checkpoint
    from distill.teachers.raft.weights import read_checkpoint as read_raft
    from distill.training.loop import read_state

    marker = tmp_path / "pwned"
    bad = tmp_path / "evil.pt"
    torch.save({"format": "distill-dwarf-checkpoint", "version": 1, "x": _Boom(str(marker))}, bad)
    for read in (read_state, read_raft, load_checkpoint):  # load_checkpoint: what train --init loads
        with pytest.raises(DataError) as e:
            read(bad)
        assert f"{UNPICKLING_REFUSED}: GLOBAL io.open" in str(e.value) and "weights_only" not in str(e.value)
    for args in (("predict", "--checkpoint", bad, "--root", tmp_path, "--split", "training", "--out", tmp_path / "p"),
                 ("teachers", "import", "raft", bad, "--out", tmp_path / "raft.safetensors")):
        r = cli(*args)
        assert r.code == 1, (args, r.stderr)
        assert r.stderr.strip() == f"error: {bad}: {UNPICKLING_REFUSED}: GLOBAL io.open", (args, r.stderr)
    assert not marker.exists()
    junk = tmp_path / "junk.pt"  # bytes that are no pickle: a broken file, not a refused one
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(DataError) as e:
        load_checkpoint(junk)
    assert str(e.value) == f"{junk}: not a readable checkpoint (UnpicklingError: Unsupported operand 110)"
