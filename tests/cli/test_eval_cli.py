"""``distill eval``: table, --json, --write-stats, skipped folders, and bad predictions (exit 1, file named)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from distill.labels.kitti_png import read_disp_png, write_disp_png


@pytest.fixture
def case(kitti_a, tmp_path):
    """A writable copy of A/eval_case's predictions, scored against the real GT."""
    pred = tmp_path / "pred"
    shutil.copytree(kitti_a / "eval_case" / "pred", pred)
    return kitti_a / "training", pred, kitti_a / "eval_case" / "obj_map_synthetic"


def test_table_and_stats(cli, case, tmp_path, kitti_a):
    gt, pred, obj = case
    r = cli("eval", "--gt", gt, "--pred", pred, "--obj-map", obj, "--write-stats", tmp_path / "stats")
    assert r.code == 0, r.stderr
    assert "stats_scene_flow_occ.txt" in r.stdout and "62.7291 %" in r.stdout and "41.0840 %" in r.stdout
    for p in (kitti_a / "eval_case" / "expected_devkit_stats").iterdir():
        assert (tmp_path / "stats" / p.name).read_text() == p.read_text()


def test_json_has_every_counter(cli, case):
    gt, pred, obj = case
    r = cli("eval", "--gt", gt, "--pred", pred, "--obj-map", obj, "--json")
    assert r.code == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["sequences"] == [2, 3] and d["skipped"] == []
    assert d["metrics"]["flow_occ"]["counts"]["px_all"] == sum(
        d["per_image"][s]["flow_occ"]["px_all"] for s in ("000002", "000003"))
    assert d["metrics"]["disp_occ_0"]["rates"]["all"] == pytest.approx(0.410840, abs=5e-7)


def test_csv_equals_json(cli, case):
    """--csv: a header row, then one row per metric whose numbers are the JSON output's, digit for digit."""
    import csv
    import io

    gt, pred, obj = case
    r = cli("eval", "--gt", gt, "--pred", pred, "--obj-map", obj, "--csv")
    assert r.code == 0, r.stderr
    rows = list(csv.DictReader(io.StringIO(r.stdout)))
    d = json.loads(cli("eval", "--gt", gt, "--pred", pred, "--obj-map", obj, "--json").stdout)
    assert [row["metric"] for row in rows] == list(d["metrics"]) and len(rows) == 8
    for row in rows:
        m = d["metrics"][row["metric"]]
        for k, v in m["rates"].items():
            assert float(row[k]) == v, (row["metric"], k)
        assert (float(row["epe_px"]) == m["epe"]) if "epe" in m else row["epe_px"] == ""
        assert int(row["images"]) == 2
    assert {r["name"] for r in rows} >= {"D1 all", "SF all"}
    assert float(rows[1]["all"]) == pytest.approx(0.410840, abs=5e-7)  # the devkit's D1-all of this case
    r = cli("eval", "--gt", gt, "--pred", pred, "--csv", "--json")
    assert r.code == 2 and "--csv" in r.stderr


def test_subset_of_folders_and_ids_without_obj_map(cli, case):
    gt, pred, _ = case
    shutil.rmtree(pred / "flow")
    (pred / "disp_0" / "000002_10.png").unlink()
    (pred / "disp_1" / "000002_10.png").unlink()
    r = cli("eval", "--gt", gt, "--pred", pred, "--json")
    assert r.code == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["sequences"] == [3] and d["skipped"] == ["flow"]
    assert set(d["metrics"]) == {"disp_noc_0", "disp_occ_0", "disp_noc_1", "disp_occ_1"}
    assert d["metrics"]["disp_occ_0"]["counts"]["px_fg"] == 0
    assert any("background" in n for n in d["notes"])
    table = cli("eval", "--gt", gt, "--pred", pred)
    assert "skipped: flow/" in table.stdout and "every pixel counts as background" in table.stdout


def test_missing_file_is_named(cli, case):
    gt, pred, obj = case
    (pred / "flow" / "000003_10.png").unlink()
    r = cli("eval", "--gt", gt, "--pred", pred, "--obj-map", obj)
    assert r.code == 1
    assert "flow/000003_10.png" in r.stderr and "missing" in r.stderr


def test_wrong_size_is_named(cli, case):
    gt, pred, _ = case
    p = pred / "disp_1" / "000002_10.png"
    d, v = read_disp_png(p)
    write_disp_png(p, d[:-1], v[:-1])
    r = cli("eval", "--gt", gt, "--pred", pred)
    assert r.code == 1 and "disp_1/000002_10.png" in r.stderr and "1242x374" in r.stderr


def test_8bit_disparity_is_refused(cli, case):
    import cv2

    gt, pred, _ = case
    p = pred / "disp_0" / "000003_10.png"
    cv2.imwrite(str(p), np.full((375, 1242), 7, np.uint8))
    r = cli("eval", "--gt", gt, "--pred", pred)
    assert r.code == 1 and "disp_0/000003_10.png" in r.stderr and "16-bit" in r.stderr


def test_empty_prediction_folder(cli, kitti_a, tmp_path):
    r = cli("eval", "--gt", kitti_a / "training", "--pred", tmp_path)
    assert r.code == 1 and "disp_0/" in r.stderr
