"""Provenance that tells the truth: rows record the device that ran, and images resolve against --root.

A label set's rows hold image paths relative to the KITTI root and the images' byte sizes (distill.labels.tree):
a moved tree trains and iterates from its new root, another tree is refused in one line naming it, and a
label set of manifest schema 2 (absolute paths) still reads.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from distill.labels.errors import ConfigError, DataError
from distill.labels.kitti_png import read_image
from distill.labels.manifest import Manifest
from distill.labels.store import LabelStore
from distill.training.dataset import LabelDataset
from tests.conftest import run_cli
from tests.reliability.figures import record

TINY = ["--preset", "smoke", "--variant", "tiny", "--workers", "0", "--seed", "1"]


def _synth(path, seed):
    from distill.synth import SynthConfig, generate_tree

    return generate_tree(path, SynthConfig(sequences=3, width=256, height=128, seed=seed, frames=12))


@pytest.fixture(scope="module")
def trees(tmp_path_factory):
    """GT labels of tree A (which the tests then move), and another tree B of the same layout and size."""
    base = tmp_path_factory.mktemp("provenance")
    a, b = _synth(base / "a", 3), _synth(base / "b", 4)
    gt = base / "gt"
    r = run_cli("generate", "--root", a, "--split", "training", "--teacher", "gt", "--out", gt, "--workers", "0")
    assert r.code == 0, r.stderr
    (base / "cfg.toml").write_text("[train]\nsteps = 2\ngt_steps = 2\n")
    return {"base": base, "a": a, "b": b, "gt": gt, "cfg": base / "cfg.toml"}


@pytest.fixture
def moved(trees):
    """Tree A under a new path for the test's duration (moved back afterwards)."""
    new = trees["base"] / "moved" / "kitti"
    new.parent.mkdir(exist_ok=True)
    shutil.move(trees["a"], new)
    yield new
    shutil.move(new, trees["a"])


def _train(trees, root, out, *extra):
    return run_cli("train", "--schedule", "gt", "--root", root, "--gt-labels", trees["gt"], "--out", out,
                   "--config", trees["cfg"], *TINY, *extra)


def _one_line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def test_rows_hold_relative_paths_and_the_device_that_ran(trees):
    row = LabelStore(trees["gt"]).table().to_pylist()[0]
    assert row["l1"] == "data_scene_flow/training/image_2/000000_10.png"
    assert row["kitti_root"] == str(trees["a"].resolve())
    assert row["device"] == "cpu"


def test_moved_tree_iterates_trains_and_resumes_from_its_new_root(trees, moved):
    ds = LabelDataset(trees["gt"], root=moved)
    sample = ds[0]
    img = read_image(moved / "data_scene_flow/training/image_2/000000_10.png")
    assert np.array_equal((sample["l1"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8), img)
    with pytest.raises(DataError, match="no longer holds"):  # without root: the old path, and what to do
        LabelDataset(trees["gt"])[0]
    r = _train(trees, moved, trees["base"] / "run_moved")
    assert r.code == 0, r.stderr[-2000:]
    r = run_cli("generate", "--root", moved, "--split", "training", "--teacher", "gt", "--out", trees["gt"],
                "--workers", "0")  # the move kept the files: nothing to relabel
    assert r.code == 0 and "nothing to do" in r.stdout, r.stderr
    record("provenance", 3)


def test_another_tree_is_refused_in_one_line(trees):
    out = trees["base"] / "run_other"
    for extra in ((), ("--dry-run",), ("--images", "kitti")):
        r = _train(trees, trees["b"], out, *extra)
        assert r.code == 2, (extra, r.stderr[-2000:])
        line = _one_line(r.stderr)
        assert str(trees["b"]) in line and "not the KITTI tree" in line and str(trees["gt"]) in line
        assert not out.exists()
    with pytest.raises(ConfigError, match="not the KITTI tree"):
        LabelDataset(trees["gt"], root=trees["b"])[0]
    record("bad_inputs", 3)


def test_labels_whose_images_changed_in_place_are_refused(trees, tmp_path):
    copy = shutil.copytree(trees["a"], tmp_path / "copy")
    ds = LabelDataset(trees["gt"], root=copy)
    ds[0]  # a copy (new mtimes, same bytes) is the same tree
    victim = copy / "data_scene_flow/training/image_3/000001_11.png"
    victim.write_bytes(victim.read_bytes() + b"\0")  # another file under the same name
    with pytest.raises(ConfigError, match="000001_11.png has"):
        LabelDataset(trees["gt"], root=copy, sequences=[1])[0]
    record("bad_inputs")


def test_schema_2_label_set_still_reads(trees, moved, tmp_path):
    """A label set written before relative paths (schema 2: absolute image paths) reads, and maps onto a new root."""
    old = shutil.copytree(trees["gt"], tmp_path / "v2")
    m = Manifest(old)
    gen = json.loads((old / "manifest" / "CURRENT").read_text())["generation"]
    path = old / "manifest" / f"samples-{gen}.parquet"
    t = pq.read_table(path)
    rows = t.to_pylist()
    for r in rows:
        for k in ("l1", "r1", "l2", "r2"):
            r[k] = str(trees["a"].resolve() / r[k])
    meta = {**t.schema.metadata, b"distill_schema_version": b"2"}
    pq.write_table(type(t).from_pylist(rows, schema=t.schema).replace_schema_metadata(meta), path)
    for p in (old / "manifest").glob("shards-*.parquet"):
        s = pq.read_table(p)
        pq.write_table(s.replace_schema_metadata({**s.schema.metadata, b"distill_schema_version": b"2"}), p)
    (old / "manifest" / "CURRENT").write_text(json.dumps({"schema_version": 2, "generation": gen}))
    assert m.read()[0].num_rows == len(rows)
    a = LabelDataset(old, root=moved)[0]
    b = LabelDataset(trees["gt"], root=moved)[0]
    assert all(np.array_equal(a[k], b[k]) for k in ("l1", "r2", "d1", "flow"))


def test_row_device_is_the_teachers_not_the_request(tmp_path):
    """A teacher that runs on the CPU whatever it is asked (as the OpenCV teacher does) is recorded as cpu."""
    from distill.generate.plan import GenerateConfig, SampleTask, sample_task, shard_tasks
    from distill.generate.run import provenance
    from distill.generate.worker import run_shard
    from distill.kitti import list_samples
    from tests.generate._tree import make_multiview

    root = make_multiview(tmp_path / "kitti", seqs=1, frames=2, w=48, h=32)
    cfg = GenerateConfig(root=root, split="multiview", teacher="tests.reliability._teacher:CPUOnlyTeacher",
                         out=tmp_path / "labels", workers=0, device="cuda:1")
    samples: list[SampleTask] = [sample_task(s) for s in list_samples(root, "multiview")]
    (task,) = shard_tasks(samples, cfg, provenance(cfg))
    assert task.device == "cuda:1"
    (row,) = run_shard(task).rows
    assert row["status"] == "ok" and row["device"] == "cpu"
