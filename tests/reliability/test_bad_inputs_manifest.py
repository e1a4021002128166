"""Bad LABELS folders, checkpoints and options: refused naming the file, non-zero exit, nothing rewritten."""

from __future__ import annotations

import hashlib
import json

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from distill.labels.manifest import SAMPLE_SCHEMA, SCHEMA_VERSION, Manifest
from tests.reliability.figures import record
from tests.reliability.test_bad_inputs_generate import DET, _gen

MV_ROOT_FRAMES = 3


def _digest(folder) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(folder)).encode() + p.read_bytes())
    return h.hexdigest()


@pytest.fixture
def labelled(cli, tmp_path):
    from tests.generate._tree import make_multiview

    root = make_multiview(tmp_path / "kitti", seqs=2, frames=MV_ROOT_FRAMES, w=48, h=32, seed=5)
    out = tmp_path / "labels"
    assert _gen(cli, root, out).code == 0
    return root, out


def _refused_everywhere(cli, root, out, name: str, words: str) -> None:
    """verify, show and a generate resume all exit 1 naming the file; the folder is byte-for-byte unchanged."""
    before = _digest(out)
    for args in (("manifest", "verify", out), ("manifest", "show", out), _gen_args(root, out)):
        r = cli(*args)
        text = r.stdout + r.stderr
        assert r.code == 1, (args, r.code, text)
        assert name in text and words in text, (args, text)
    assert _digest(out) == before
    record("bad_inputs")


def _gen_args(root, out):
    return ("generate", "--root", root, "--split", "multiview", "--teacher", DET, "--out", out, "--workers", "0")


def test_truncated_parquet_fragment(cli, labelled):
    root, out = labelled
    m = Manifest(out)
    rows = m.read()[0].to_pylist()[:1]
    m.commit(rows, name="extra")  # a fragment beside the compacted tables
    frag = next((out / "manifest" / "fragments").glob("extra.*.samples.parquet"))
    frag.write_bytes(frag.read_bytes()[: frag.stat().st_size // 2])
    _refused_everywhere(cli, root, out, frag.name, "not a readable Parquet file")


def test_truncated_compacted_table(cli, labelled):
    root, out = labelled
    t = out / "manifest" / "samples-1.parquet"
    t.write_bytes(t.read_bytes()[:-100])
    _refused_everywhere(cli, root, out, "samples-1.parquet", "not a readable Parquet file")


def test_manifest_of_another_schema_version(cli, labelled):
    root, out = labelled
    cur = out / "manifest" / "CURRENT"
    good, other = SCHEMA_VERSION, SCHEMA_VERSION + 1
    cur.write_text(json.dumps({"schema_version": other, "generation": 1}))
    _refused_everywhere(cli, root, out, "CURRENT", f"schema version {other} is not {good}")
    cur.write_text(json.dumps({"schema_version": good, "generation": 1}))  # and a table whose own metadata differs
    t = out / "manifest" / "samples-1.parquet"
    table = pq.read_table(t)
    pq.write_table(table.replace_schema_metadata({b"distill_schema_version": str(other).encode()}), t)
    _refused_everywhere(cli, root, out, "samples-1.parquet", f"schema version {other} is not {good}")


def test_manifest_path_outside_labels(cli, labelled, tmp_path):
    root, out = labelled
    (tmp_path / "evil.h5").write_bytes(b"not yours")
    t = out / "manifest" / "samples-1.parquet"
    rows = pq.read_table(t).to_pylist()
    rows[0]["shard"] = "../evil.h5"
    table = pa.Table.from_pylist(rows, schema=SAMPLE_SCHEMA)
    pq.write_table(table.replace_schema_metadata({b"distill_schema_version": str(SCHEMA_VERSION).encode()}), t)
    _refused_everywhere(cli, root, out, "manifest", "'../evil.h5' resolves outside the labels folder")
    assert (tmp_path / "evil.h5").read_bytes() == b"not yours"


def test_train_validation_overlap_refused(cli, tmp_path):
    from tests.kitti.kitti_trees import scene_flow_split

    scene_flow_split(tmp_path / "kitti" / "data_scene_flow" / "training", seqs=(0, 1, 2, 3))
    gt = tmp_path / "gt"
    assert _gen(cli, tmp_path / "kitti", gt, teacher="gt", split="training").code == 0
    run = tmp_path / "run"
    r = cli("train", "--schedule", "gt", "--root", tmp_path / "kitti", "--gt-labels", gt, "--out", run, "--preset",
            "smoke", "--variant", "tiny", "--train-sequences", "0-2", "--val-sequences", "2-3", "--dry-run")
    assert r.code == 2 and "training sequences overlap the validation sequences: 2" in r.stderr, r.stderr
    assert not run.exists()
    record("bad_inputs")


def test_checkpoint_of_another_variant(cli, tmp_path):
    import torch

    from distill.student import build_student
    from distill.student.checkpoint import save_checkpoint

    torch.manual_seed(0)
    ck = save_checkpoint(tmp_path / "tiny.pt", build_student("tiny"), provenance={"test": True})
    before = ck.read_bytes()
    out = tmp_path / "pred"
    r = cli("predict", "--checkpoint", ck, "--root", tmp_path, "--out", out, "--variant", "full")
    assert r.code == 2 and str(ck) in r.stderr and "variant 'tiny'" in r.stderr, r.stderr
    assert ck.read_bytes() == before and not out.exists()
    record("bad_inputs")


def test_lost_current(cli, labelled):
    """A deleted manifest/CURRENT is reported as that (not as orphan shards), and a resume does not relabel."""
    root, out = labelled
    (out / "manifest" / "CURRENT").unlink()
    _refused_everywhere(cli, root, out, "CURRENT", "is missing")
