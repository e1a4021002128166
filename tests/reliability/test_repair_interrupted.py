"""An interrupted repair, or one against the wrong tree, never reads as "ok": `distill manifest repair` (a real
subprocess) SIGKILLed at fault points or sent SIGINT leaves LABELS/REPAIR, verify exits 1 naming the command
that finishes it, and that command (or a plain generate) brings back labels equal to an uninterrupted run's."""

from __future__ import annotations

import json
import shutil
import signal
import time

import pytest

from distill.labels.journal import journal_path
from tests.generate._tree import make_multiview
from tests.reliability import _gen
from tests.reliability.figures import record

# the repair of one deleted shard (2 samples): its journal, its failed rows (commit), their compaction, the
# relabelling's teacher call, shard rename and compaction, and the commit of the repair (journal removal)
POINTS = ["repair-journal@1", "commit@1", "repair-marked@1", "compact@1", "teacher@1", "shard-renamed@1",
          "compact@2", "repair-commit@1"]


@pytest.fixture
def deleted(mv_reference, tmp_path):
    """A copy of the reference labels with one shard (2 samples) deleted."""
    out = tmp_path / "labels"
    shutil.copytree(mv_reference[0], out)
    sorted((out / "shards").rglob("*.h5"))[1].unlink()
    return out


def _unfinished(cli, out) -> str:
    """verify of a set whose repair is unfinished: exit 1, one line naming the command that finishes it."""
    r = cli("manifest", "verify", out)
    assert r.code == 1, r.stdout
    line = f"run `distill manifest repair {out}` to finish it"
    assert sum("a repair is unfinished" in x and line in x for x in r.stdout.splitlines()) == 1, r.stdout
    assert journal_path(out).is_file()
    return r.stdout


def _finished_like_reference(cli, out, ref) -> None:
    r = cli("manifest", "verify", out)
    assert r.code == 0, r.stdout
    assert "10 samples (10 labelled, 0 unlabelled, 0 failed), 5 shards, 0 problems" in r.stdout, r.stdout
    assert not journal_path(out).exists() and not list(out.glob(".REPAIR.tmp-*"))
    assert not _gen.same_labels(_gen.labels_of(out), ref[1])
    assert not _gen.leftovers(out)


def test_verify_counts_the_samples_of_a_missing_shard(cli, deleted):
    r = cli("manifest", "verify", deleted)
    assert r.code == 1
    assert f"2 samples unlabelled (their shard is missing): run `distill manifest repair {deleted}`" in r.stdout
    assert "FAILED: 10 samples (8 labelled, 2 unlabelled, 0 failed)" in r.stdout, r.stdout


@pytest.mark.parametrize("point", POINTS)
def test_repair_killed_then_rerun(cli, deleted, mv_reference, point):
    p = _gen.run(["manifest", "repair", str(deleted)], DISTILL_FAULT_POINT=point)
    assert p.returncode == -9, f"{point} not reached (rc {p.returncode}): {p.stderr[-2000:]}"
    _unfinished(cli, deleted)
    r = cli("manifest", "repair", deleted, "--json")
    assert r.code == 0, (r.stdout, r.stderr)
    res = json.loads(r.stdout)
    assert res["ok"] and res["committed"] and res["resumed"]
    _finished_like_reference(cli, deleted, mv_reference)
    record("repair_kills")


@pytest.mark.parametrize("point", ["repair-marked@1", "repair-commit@1"])
def test_repair_killed_then_generate_finishes_it(cli, deleted, mv_tree, mv_reference, point):
    p = _gen.run(["manifest", "repair", str(deleted)], DISTILL_FAULT_POINT=point)
    assert p.returncode == -9, p.stderr[-2000:]
    out = _unfinished(cli, deleted)
    if point == "repair-marked@1":
        assert "2 samples unlabelled (a repair removed their damaged shard)" in out, out
    r = cli(*_gen.gen_args(mv_tree, deleted))
    assert r.code == 0, r.stderr
    _finished_like_reference(cli, deleted, mv_reference)
    record("repair_kills")


def test_repair_interrupted_by_sigint_then_rerun(cli, deleted, mv_reference):
    """Ctrl-C while the repair relabels (the teacher sleeps 1 s per sample)."""
    p = _gen.popen(["manifest", "repair", str(deleted)], DISTILL_TEST_TEACHER_DELAY="1.0")
    assert _gen.wait_for(journal_path(deleted)), p.communicate()[1][-2000:]
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode != 0, err[-2000:]
    _unfinished(cli, deleted)
    assert cli("manifest", "repair", deleted).code == 0
    _finished_like_reference(cli, deleted, mv_reference)
    record("repair_kills")


def _other_tree(tmp_path):
    """Another tree with the same sample names (its images of other sizes: the tree identity of distill.labels.tree)."""
    return make_multiview(tmp_path / "other", seqs=_gen.SEQS, frames=_gen.FRAMES, w=_gen.W + 16, h=_gen.H, seed=8)


@pytest.mark.parametrize("where", ["empty", "other-tree"])
def test_repair_from_the_wrong_root_leaves_the_set_damaged(cli, deleted, mv_reference, tmp_path, where):
    root = tmp_path / "empty" if where == "empty" else _other_tree(tmp_path)
    root.mkdir(exist_ok=True)
    r = cli("manifest", "repair", deleted, "--root", root)
    assert r.code == 3, (r.stdout, r.stderr)
    assert "left to relabel: 2 multiview samples" in r.stdout and "the repair is unfinished" in r.stdout
    out = _unfinished(cli, deleted)
    assert "2 samples unlabelled (a repair removed their damaged shard)" in out, out
    assert "FAILED: 10 samples (8 labelled, 2 unlabelled, 0 failed)" in out, out
    assert cli("manifest", "verify", deleted).code == 1  # and stays so
    r = cli("manifest", "repair", deleted)  # from the tree the rows record
    assert r.code == 0, (r.stdout, r.stderr)
    _finished_like_reference(cli, deleted, mv_reference)
    record("repairs")


def test_generate_relabels_a_bit_flipped_shard(cli, mv_reference, mv_tree, tmp_path):
    out = tmp_path / "labels"
    shutil.copytree(mv_reference[0], out)
    p = sorted((out / "shards").rglob("*.h5"))[0]
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0x40
    p.write_bytes(bytes(data))
    assert cli("manifest", "verify", out).code == 1
    r = cli(*_gen.gen_args(mv_tree, out))
    assert r.code == 0 and "labelled 2 samples" in r.stdout, (r.stdout, r.stderr)
    _finished_like_reference(cli, out, mv_reference)
    record("repairs")


@pytest.mark.parametrize("garbage", [b"\x00\xffnot json", b'{"schema_version": 3, "generation": 7}'],
                         ids=["bytes", "dangling"])
def test_repair_restores_a_garbage_current(cli, mv_reference, tmp_path, garbage):
    out = tmp_path / "labels"
    shutil.copytree(mv_reference[0], out)
    (out / "manifest" / "CURRENT").write_bytes(garbage)
    r = cli("manifest", "verify", out)
    assert r.code == 1 and ("CURRENT" in r.stdout or "samples-7.parquet" in r.stdout), r.stdout
    r = cli("manifest", "repair", out, "--json")
    assert r.code == 0, (r.stdout, r.stderr)
    assert json.loads(r.stdout)["restored_generation"] == 1
    _finished_like_reference(cli, out, mv_reference)
    record("repairs")


def test_repair_rebuilds_a_garbage_shard_table(cli, mv_reference, tmp_path):
    out = tmp_path / "labels"
    shutil.copytree(mv_reference[0], out)
    table = out / "manifest" / "shards-1.parquet"
    before = table.read_bytes()
    table.write_bytes(before[: len(before) // 3])
    assert cli("manifest", "verify", out).code == 1
    r = cli("manifest", "repair", out, "--json")
    assert r.code == 0, (r.stdout, r.stderr)
    assert json.loads(r.stdout)["rebuilt"] == [str(table)]
    _finished_like_reference(cli, out, mv_reference)
    record("repairs")


def test_repair_names_a_garbage_sample_table_to_remove(cli, mv_reference, mv_tree, tmp_path):
    out = tmp_path / "labels"
    shutil.copytree(mv_reference[0], out)
    table = out / "manifest" / "samples-1.parquet"
    table.write_bytes(b"garbage")
    r = cli("manifest", "repair", out)
    assert r.code == 1, (r.stdout, r.stderr)
    assert f"remove {table} and {out / 'manifest' / 'shards-1.parquet'} and manifest/CURRENT" in r.stdout, r.stdout
    assert cli("manifest", "verify", out).code == 1
    for name in ("samples-1.parquet", "shards-1.parquet", "CURRENT"):  # what the message says
        (out / "manifest" / name).unlink()
    assert cli(*_gen.gen_args(mv_tree, out)).code == 0
    _finished_like_reference(cli, out, mv_reference)
    record("repairs")


def test_train_says_which_samples_it_skips(cli, deleted):
    """What train prints (its --dry-run and its log) about a set whose repair was killed after marking the rows."""
    from distill.labels.store import LabelStore
    from distill.training.skipped import skipped_line

    p = _gen.run(["manifest", "repair", str(deleted)], DISTILL_FAULT_POINT="repair-marked@1")
    assert p.returncode == -9, p.stderr[-2000:]
    line = skipped_line(LabelStore(deleted), "multiview", [0, 1], f"--labels {deleted}")
    cmd = f"distill manifest repair {deleted}"
    assert line == (f"--labels {deleted}: skipping 2 of 10 samples of the selection (2 unlabelled, their damaged "
                    f"shard removed: run `{cmd}`; a repair of {deleted} is unfinished: run `{cmd}`)"), line
    assert skipped_line(LabelStore(deleted), "multiview", [1], "x").startswith("x: skipping 0 of 5 samples")
    assert cli("manifest", "repair", deleted).code == 0
    assert skipped_line(LabelStore(deleted), "multiview", [0, 1], "x") is None


def test_repair_of_a_moved_tree_names_its_root(cli, mv_reference, tmp_path):
    """Killed while relabelling from a moved tree: verify names the command with the --root it was given."""
    tree = _gen.tree(tmp_path / "kitti")
    out = tmp_path / "labels"
    assert cli(*_gen.gen_args(tree, out)).code == 0
    sorted((out / "shards").rglob("*.h5"))[1].unlink()
    moved = tmp_path / "moved"
    shutil.move(tree, moved)
    p = _gen.run(["manifest", "repair", str(out), "--root", str(moved)], DISTILL_FAULT_POINT="teacher@1")
    assert p.returncode == -9, p.stderr[-2000:]
    r = cli("manifest", "verify", out)
    cmd = f"distill manifest repair {out} --root {moved.resolve()}"
    assert r.code == 1 and f"run `{cmd}` to finish it" in r.stdout, r.stdout
    assert cli(*cmd.split()[1:]).code == 0
    _finished_like_reference(cli, out, mv_reference)
    record("repair_kills")


def test_train_dry_run_names_the_skipped_samples(cli, tmp_path):
    """GT labels whose repair could not relabel (an empty root): train --dry-run says what it skips and why."""
    from distill.kitti import parse_sequences
    from distill.labels.store import LabelStore
    from distill.synth import SynthConfig, generate_tree

    root = generate_tree(tmp_path / "kitti", SynthConfig(sequences=3, width=256, height=128, seed=3, frames=12))
    gt = tmp_path / "gt"
    assert cli("generate", "--root", root, "--split", "training", "--teacher", "gt", "--out", gt,
               "--workers", "0", "--shard-size", "1").code == 0
    sorted((gt / "shards").rglob("*.h5"))[0].unlink()
    (tmp_path / "empty").mkdir()
    assert cli("manifest", "repair", gt, "--root", tmp_path / "empty").code == 3
    (tmp_path / "cfg.toml").write_text("[train]\nsteps = 2\ngt_steps = 2\n")
    args = ["train", "--schedule", "gt", "--root", root, "--gt-labels", gt, "--out", tmp_path / "run", "--config",
            tmp_path / "cfg.toml", "--preset", "smoke", "--variant", "tiny", "--workers", "0", "--dry-run"]
    js = json.loads(cli(*args, "--json").stdout)
    train = parse_sequences(js["train_sequences"])
    store = LabelStore(gt)
    n = len(store.ids(split="training", sequences=train, status="failed"))
    m = len(store.ids(split="training", sequences=train, status=None))
    cmd = f"distill manifest repair {gt}"
    want = (f"--gt-labels {gt}: skipping {n} of {m} samples of the selection ({n} unlabelled, their damaged shard "
            f"removed: run `{cmd}`; a repair of {gt} is unfinished: run `{cmd}`)")
    assert n >= 1 and js["skipped"] == [want], js["skipped"]
    r = cli(*args)
    assert r.code == 0 and r.stdout.count(want) == 1, r.stdout


@pytest.mark.parametrize("kind", ["shards", "samples"])
def test_garbage_fragment(cli, mv_tree, mv_reference, tmp_path, kind):
    """A generate killed before its compaction leaves fragments; one of them garbage. A shard fragment is rebuilt
    from the shard files; a sample fragment is named to remove, and repair then generate bring the set back."""
    out = tmp_path / "labels"
    p = _gen.run(_gen.gen_args(mv_tree, out), DISTILL_FAULT_POINT="compact@1")
    assert p.returncode == -9, p.stderr[-2000:]
    frag = sorted((out / "manifest" / "fragments").glob(f"*.{kind}.parquet"))[0]
    frag.write_bytes(b"PAR1 garbage")
    assert cli("manifest", "verify", out).code == 1
    r = cli("manifest", "repair", out, "--json")
    if kind == "shards":
        assert r.code == 0, (r.stdout, r.stderr)
        assert json.loads(r.stdout)["rebuilt"] == [str(frag)]
    else:
        assert r.code == 1, (r.stdout, r.stderr)
        assert f"remove {frag}; then `distill manifest repair {out}`" in json.loads(r.stdout)["notes"][0]
        frag.unlink()
        assert cli("manifest", "repair", out).code == 0
        assert cli(*_gen.gen_args(mv_tree, out)).code == 0
    assert cli(*_gen.gen_args(mv_tree, out)).code == 0  # compacts what the kill left
    _finished_like_reference(cli, out, mv_reference)
    record("repairs")
