"""manifests.atomic: a failed write leaves the old file and no temporary; a good one replaces it whole."""

import pytest

from manifests.atomic import atomic_path, write_text_atomic


def test_failed_write_keeps_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "stats.txt"
    write_text_atomic(target, "old\n")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stats.txt"]


def test_temporary_keeps_the_suffix_and_replaces_the_target(tmp_path):
    target = tmp_path / "chart.png"
    with atomic_path(target) as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path and tmp.name.startswith(".")
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new" and sorted(p.name for p in tmp_path.iterdir()) == ["chart.png"]
