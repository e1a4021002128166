"""Paths read from a manifest or a record stay inside their root: ``../``, an absolute path and a symlink that
leads out are refused at every point that reads them (manifest readers, verify, the training loader and its tree
check, show), in one line naming the manifest, the row, the key and the path; ``verify --hash`` tells a tree of
same-size images from the labelled one."""

from __future__ import annotations

import json
import os
import shutil

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from distill.labels.errors import DataError
from distill.labels.manifest import SAMPLE_SCHEMA, SCHEMA_VERSION, Manifest, inside
from distill.labels.tree import image_path
from distill.labels.within import within
from tests.reliability.figures import record
from tests.reliability.test_bad_inputs_generate import _gen

MV = "data_scene_flow_multiview/training"
SID = "kitti15/multiview/000000_00"


def _uncompressed(root) -> None:
    """Rewrite every PNG of ``root`` without compression: its size is then a function of W×H alone, so another
    image of the same size has the same bytes count (what a size-only tree check cannot tell apart)."""
    for p in sorted(root.rglob("*.png")):
        cv2.imwrite(str(p), cv2.imread(str(p), cv2.IMREAD_UNCHANGED), [cv2.IMWRITE_PNG_COMPRESSION, 0])


@pytest.fixture
def labelled(cli, tmp_path):
    root = tmp_path / "kitti"  # a training split too: train's dry run validates on it
    r = cli("synth", root, "--preset", "test", "--num-sequences", "2", "--frames", "12", "--width", "64",
            "--height", "32")
    assert r.code == 0, r.stderr
    _uncompressed(root)
    out = tmp_path / "labels"
    r = _gen(cli, root, out, "--sequences", "0")
    assert r.code == 0, r.stderr
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copy(root / MV / "image_2" / "000000_00.png", outside / "secret.png")  # same bytes: sizes match
    return root, out, outside / "secret.png"


def _set_row(out, sid: str, **values) -> None:
    """Rewrite the compacted samples table with ``values`` in the row of ``sid`` (as a tampered manifest)."""
    Manifest(out).compact()
    gen = json.loads((out / "manifest" / "CURRENT").read_text())["generation"]
    t = out / "manifest" / f"samples-{gen}.parquet"
    rows = pq.read_table(t).to_pylist()
    for r in rows:
        if r["sample_id"] == sid:
            r.update(values)
    table = pa.Table.from_pylist(rows, schema=SAMPLE_SCHEMA)
    pq.write_table(table.replace_schema_metadata({b"distill_schema_version": str(SCHEMA_VERSION).encode()}), t)


def _train(cli, root, out, tmp_path):
    return cli("train", "--schedule", "px", "--root", root, "--labels", out, "--out", tmp_path / "run",
               "--train-sequences", "0", "--val-sequences", "1", "--dry-run")


def _readers(cli, root, out, tmp_path):
    """Every command that reads the rows' image paths: (name, result)."""
    yield "verify", cli("manifest", "verify", out)
    yield "show", cli("show", "--labels", out, "--id", SID, "--out", tmp_path / "show.png")
    yield "train", _train(cli, root, out, tmp_path)
    yield "generate", _gen(cli, root, out, "--sequences", "0")


def _refused_everywhere(cli, root, out, tmp_path, words: tuple[str, ...], skip: tuple[str, ...] = ()) -> None:
    for name, r in _readers(cli, root, out, tmp_path):
        if name in skip:
            continue
        text = r.stdout + r.stderr
        assert r.code == 1, (name, r.code, text)
        assert "Traceback" not in text, (name, text)
        for w in words:
            assert w in text, (name, w, text)
    record("bad_inputs")


def test_dotdot_row_refused_by_every_reader(cli, labelled, tmp_path):
    root, out, secret = labelled
    _set_row(out, SID, l1="../outside/secret.png")
    _refused_everywhere(cli, root, out, tmp_path,
                        (str(out / "manifest"), SID, "l1", "'../outside/secret.png'", "outside the KITTI root"))
    assert not (tmp_path / "show.png").exists() and not (tmp_path / "run").exists()


def test_absolute_row_refused_by_every_reader(cli, labelled, tmp_path):
    root, out, secret = labelled
    _set_row(out, SID, r2=str(secret))
    _refused_everywhere(cli, root, out, tmp_path, (str(out / "manifest"), SID, "r2", repr(str(secret)), "absolute"))


def test_symlink_leading_out_refused_by_every_reader(cli, labelled, tmp_path):
    root, out, secret = labelled
    img = root / MV / "image_2" / "000000_00.png"
    img.unlink()
    img.symlink_to(secret)  # inside the tree by name, outside it on disk; same bytes, so sizes and hashes match
    # generate discovers the tree afresh (no manifest path is followed), so only the manifest's readers count here
    _refused_everywhere(cli, root, out, tmp_path, (SID, "l1", "'data_scene_flow_multiview/training/image_2/"
                                                   "000000_00.png'", "through a symlink"), skip=("generate",))


@pytest.mark.parametrize("how", ["dotdot", "absolute", "symlink"])
def test_training_loader_refuses_each_escape(labelled, how):
    """The Dataset's own reading point, past the CLI's up-front check: no file outside the root is opened. A row
    that leads out on its face is refused by the store that would hand it to the loader; a symlink by the loader."""
    from distill.labels.store import LabelStore
    from distill.training.data import StoreItem, StoreSource

    root, out, secret = labelled
    if how == "symlink":
        img = root / MV / "image_3" / "000000_01.png"
        img.unlink()
        img.symlink_to(secret)
        src = StoreSource({"proxy": LabelStore(out)}, [StoreItem("proxy", SID)], root=None)
        with pytest.raises(DataError, match=f"{SID} r2: .*through a symlink"):
            src.load(0)
        return
    _set_row(out, SID, r1="../outside/secret.png" if how == "dotdot" else str(secret))
    with pytest.raises(DataError, match=f"row {SID} r1: path"):
        LabelStore(out)


def test_within_helper_and_shard_paths(tmp_path):
    """The one helper behind both kinds of manifest path: the result is resolved, escapes are refused."""
    (tmp_path / "root" / "a").mkdir(parents=True)
    (tmp_path / "root" / "a" / "f").write_text("x")
    os.symlink(tmp_path, tmp_path / "root" / "up")
    assert within(tmp_path / "root", "a/../a/f", "m", "row r k") == (tmp_path / "root" / "a" / "f").resolve()
    for rel, words in (("../x", "resolves outside"), ("/etc/passwd", "is absolute"), ("up/secret", "through a symlink"),
                       ("", "empty")):
        with pytest.raises(DataError, match=words) as e:
            within(tmp_path / "root", rel, tmp_path / "m.parquet", "row r k", "the KITTI root")
        assert str(e.value).startswith(f"{tmp_path / 'm.parquet'}: row r k")
    with pytest.raises(DataError, match="through a symlink"):  # shard paths go through the same helper
        inside(tmp_path / "root", "up/evil.h5")


def test_schema2_absolute_path_outside_its_root_refused(tmp_path):
    row = {"sample_id": "s", "kitti_root": str(tmp_path / "k"), "l1": str(tmp_path / "k" / "a.png"),
           "r1": "/etc/passwd"}
    assert image_path(row, "l1", tmp_path / "moved") == (tmp_path / "moved" / "a.png").resolve()
    with pytest.raises(DataError, match="row s r1: path '/etc/passwd' is absolute and outside the KITTI root"):
        image_path(row, "r1")


def test_shipped_record_file_stays_in_its_folder(tmp_path, monkeypatch):
    """A config path key relative to a root: a shipped student's record names its weights file in its folder."""
    import distill.student.pretrained as pre

    name = pre.names()[0]
    rec = json.loads((pre.HERE / f"{pre.entry(name).record}.json").read_text())
    here = tmp_path / "pretrained"
    here.mkdir()
    (here / f"{pre.entry(name).record}.json").write_text(json.dumps({**rec, "file": "../elsewhere.pt"}))
    monkeypatch.setattr(pre, "HERE", here)
    with pytest.raises(DataError, match="key file: path '../elsewhere.pt' resolves outside"):
        pre.pretrained_path(name)


def test_hash_tells_same_size_trees_apart(cli, labelled, tmp_path):
    root, out, _ = labelled
    other = tmp_path / "other"
    shutil.copytree(root, other)
    p = other / MV / "image_2" / "000000_01.png"
    img = cv2.imread(str(p))
    cv2.imwrite(str(p), np.ascontiguousarray(255 - img), [cv2.IMWRITE_PNG_COMPRESSION, 0])
    assert p.stat().st_size == (root / MV / "image_2" / "000000_01.png").stat().st_size
    assert cli("manifest", "verify", out, "--root", other).code == 0  # sizes alone cannot tell
    r = cli("manifest", "verify", out, "--root", other, "--hash")
    assert r.code == 1, r.stdout + r.stderr
    assert f"--root {other}: not the images {out} was labelled from" in r.stdout
    assert "2 of" in r.stdout and "has sha256" in r.stdout  # frame 01 is l2 of pair 00 and l1 of pair 01
    assert cli("manifest", "verify", out, "--hash").code == 0  # the labelled tree itself
    assert cli("manifest", "verify", out, "--root", root, "--hash").code == 0
    rows = Manifest(out).read()[0].to_pylist()
    assert all(set(json.loads(r["input_sha256"])) == {"l1", "r1", "l2", "r2"} for r in rows)


def test_schema3_tables_still_read(cli, labelled):
    """A table written before input_sha256 (schema 3) reads, with the column null; --hash says what it skipped."""
    root, out, _ = labelled
    Manifest(out).compact()
    gen = json.loads((out / "manifest" / "CURRENT").read_text())["generation"]
    for name in (f"samples-{gen}.parquet", f"shards-{gen}.parquet"):
        t = pq.read_table(out / "manifest" / name)
        if "input_sha256" in t.column_names:
            t = t.drop_columns(["input_sha256"])
        pq.write_table(t.replace_schema_metadata({b"distill_schema_version": b"3"}), out / "manifest" / name)
    (out / "manifest" / "CURRENT").write_text(json.dumps({"schema_version": 3, "generation": gen}))
    rows = Manifest(out).read()[0].to_pylist()
    assert rows and all(r["input_sha256"] is None for r in rows)
    r = cli("manifest", "verify", out, "--hash")
    assert r.code == 0, r.stdout
    assert f"note: --hash: {len(rows)} of {len(rows)} samples record no content hash" in r.stdout


def test_discovery_refuses_a_symlink_that_leads_out(cli, labelled):
    """generate discovers its images afresh: a symlink out of the tree makes its samples unusable (a failed row
    naming it), so no label set is written that its readers would then refuse."""
    import json as _json

    root, out, secret = labelled
    img = root / MV / "image_2" / "000000_00.png"
    img.unlink()
    img.symlink_to(secret)
    r = cli("splits", "--root", root, "--json", "--headers-only")
    assert r.code == 3
    hits = [p for p in _json.loads(r.stdout)["problems"] if "leads outside the KITTI root" in p]
    assert hits == [f"{SID}: {MV}/image_2/000000_00.png: a symlink that leads outside the KITTI root (to "
                    f"{secret.resolve()})"], hits
    fresh = out.parent / "fresh"
    assert _gen(cli, root, fresh, "--sequences", "0").code == 3  # found problems: the sample failed
    row = Manifest(fresh).read()[0].to_pylist()[0]
    assert row["sample_id"] == SID and row["status"] == "failed" and "leads outside" in row["error"]
    assert cli("manifest", "verify", fresh).code == 3  # intact, with a failed sample whose images are never read


def test_show_refuses_labels_with_another_trees_root(cli, labelled, tmp_path):
    """show --labels --root: the images come from --root, which must be the tree the labels were made from (its
    GT beside another tree's images and labels would be a contradiction, not a picture)."""
    root, out, _ = labelled
    other = tmp_path / "other"
    shutil.copytree(root, other)
    p = other / MV / "image_2" / "000000_00.png"
    cv2.imwrite(str(p), cv2.imread(str(p)))  # compressed again: another size
    r = cli("show", "--labels", out, "--id", SID, "--root", other, "--out", tmp_path / "x.png")
    assert r.code == 2, r.stderr
    assert f"--root {other}: not the KITTI tree {out} was labelled from" in r.stderr
    assert not (tmp_path / "x.png").exists()
    r = cli("show", "--labels", out, "--id", SID, "--out", tmp_path / "y.png")
    assert r.code == 0, r.stderr
