"""``distill report``: the three page kinds checked without a browser (every reference a file inside the folder,
nothing external, UTF-8) and by value: the label set's counts and quality are the manifest's and
``distill manifest quality``'s, the run's scores its val.jsonl's, the table's numbers results.json's."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from distill.labels.manifest import SCHEMA_VERSION
from tests.cli._report_html import parse, table_with
from tests.conftest import run_cli

REPO = Path(__file__).resolve().parents[2]
TABLE = REPO / "docs" / "results" / "table2_cpu"


@pytest.fixture(scope="module")
def label_set(tmp_path_factory):
    """OpenCV labels of one synthetic sequence (11 pairs, dense GT beside them), one row marked failed."""
    from distill.labels.manifest import Manifest
    from distill.synth import SynthConfig, generate_tree

    base = tmp_path_factory.mktemp("report_labels")
    root = generate_tree(base / "kitti", SynthConfig(sequences=1, width=256, height=128, seed=5, frames=12))
    labels = base / "labels"
    r = run_cli("generate", "--root", root, "--split", "multiview", "--teacher", "opencv", "--out", labels,
                "--sequences", "0", "--workers", "0")
    assert r.code == 0, r.stderr
    samples, _ = Manifest(labels).read()
    row = {k: v for k, v in samples.to_pylist()[-1].items() if k != "committed_at"}
    row.update(status="failed", error="RuntimeError: the teacher ran out of memory", shard=None, shard_index=None)
    Manifest(labels).commit([row], name="test")
    gt = base / "gt"
    assert run_cli("generate", "--root", root, "--split", "training", "--teacher", "gt", "--out", gt,
                   "--workers", "0").code == 0
    return labels, row["sample_id"], gt


def test_label_set_page(label_set, tmp_path):
    from distill.generate.inspect import stats
    from distill.generate.quality import quality

    labels, failed_id, _ = label_set
    out = tmp_path / "page"
    r = run_cli("report", labels, "--out", out, "--panels", "1")
    assert r.code == 0, r.stderr
    assert "labels page, 1 image(s)" in r.stderr
    p = parse(out)
    st = stats(labels)
    assert p.facts["samples"] == str(st["samples"]) == "11"
    assert p.facts["status ok"] == str(st["ok"]) == "10" and p.facts["status failed"] == str(st["failed"]) == "1"
    assert p.facts["shards"] == str(st["shards"]) and p.facts["bytes"].startswith(f"{st['bytes']} ")
    assert p.facts["teacher"] == "opencv" and p.facts["manifest schema version"] == str(SCHEMA_VERSION)
    counts = table_with(p, "status")
    assert counts[1:] == [[c["split"], c["source"], c["status"], str(c["samples"])]
                          for c in st["by_split_source_status"]]
    cov = table_with(p, "sequence")
    assert cov[1][:6] == ["multiview", "0", "11", "10", "1", "0–10"]
    q = quality(labels)
    assert q["results"]
    qt = table_with(p, "devkit metric")
    assert qt[0][3] == "outliers, all GT px (%)"
    assert {(row[0], row[1]): row[3] for row in qt[1:]} == {(x["source"], x["metric"]): f"{100 * x['all']:.2f}"
                                                          for x in q["results"]}
    assert len(qt) - 1 == len(q["results"]) and qt[1][1:3] == ["disp_occ_0", "D1, all GT"]
    assert p.facts["skipped (no GT)"] == str(q["skipped_without_gt"])
    problems = table_with(p, "reason")
    assert problems[1] == [failed_id, "opencv", "failed", "1", "RuntimeError: the teacher ran out of memory"]
    imgs = [v for t, k, v in p.refs if t == "img"]
    assert imgs == ["sample_1.png"]


def test_a_gt_label_set_page_without_panels(label_set, tmp_path):
    _, _, gt = label_set
    out = tmp_path / "page"
    r = run_cli("report", gt, "--out", out, "--panels", "0")
    assert r.code == 0, r.stderr
    p = parse(out)
    assert not [v for t, k, v in p.refs if t == "img"] and not list(out.glob("*.png"))
    assert p.facts["teacher"] == "gt" and p.facts["samples"] == p.facts["status ok"] == "1"
    html = (out / "index.html").read_text(encoding="utf-8")
    assert "the label set holds GT only (source gt)" in html and "none failed" in html


@pytest.fixture
def run_folder(tmp_path):
    """A run folder as `distill train` leaves it: config.toml, val.jsonl, a stage checkpoint; no curves.png."""
    import tomli_w

    from distill.student import build_student
    from distill.student.checkpoint import save_checkpoint

    run = tmp_path / "run"
    run.mkdir()
    config = {"run": {"schedule": "px", "preset": "smoke", "variant": "tiny", "seed": 0}, "train": {},
              "loop": {"val_every": 1}}
    (run / "config.toml").write_text(tomli_w.dumps(config), encoding="utf-8")
    recs = [{"stage": 0, "stage_name": "px", "step": s, "global_step": s, "D1-all": 70.0 - s, "D2-all": 90.0 - s,
             "Fl-all": 88.0 - 2 * s, "SF-all": 98.0 - s, "Fl-noc": 80.5 - s} for s in range(4)]
    (run / "val.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs), encoding="utf-8")
    save_checkpoint(run / "stage0_px.pt", build_student("tiny"),
                    provenance={"schedule": "px", "stage": "px", "steps": 3, "seed": 0, "config": config})
    return run, recs


def test_run_page(run_folder, tmp_path):
    run, recs = run_folder
    out = tmp_path / "page"
    r = run_cli("report", run, "--out", out)
    assert r.code == 0, r.stderr
    p = parse(out)
    scores = table_with(p, "held-out outliers (%)")
    last = recs[-1]
    assert scores[1:] == [[k, f"{v:.2f}"] for k, v in last.items() if "-" in k]
    assert p.facts["global step"] == "3" and p.facts["validations"] == "4"
    from distill.labels.shard import sha256_file

    prov = {row[0]: row[1] for row in table_with(p, "stage0_px.pt")[1:]}
    assert prov["steps"] == "3" and prov["variant"] == "tiny" and prov["schedule"] == "px" and prov["seed"] == "0"
    assert prov["bytes"].startswith(f"{(run / 'stage0_px.pt').stat().st_size} ")
    assert prov["sha256"] == sha256_file(run / "stage0_px.pt")
    assert prov["config"] == "the run's config (as in config.toml)"
    assert [v for t, k, v in p.refs if t == "img"] == ["curves.png"]  # drawn from val.jsonl
    assert (out / "curves.png").is_file() and not (run / "curves.png").exists()  # the run folder is only read
    assert 'schedule = "px"' in (out / "index.html").read_text(encoding="utf-8")


def test_table_page(tmp_path):
    results = json.loads((TABLE / "results.json").read_text(encoding="utf-8"))
    out = tmp_path / "page"
    r = run_cli("report", TABLE, "--out", out)
    assert r.code == 0, r.stderr
    p = parse(out)
    table = table_with(p, "F1-All (ours)")
    cols = list(results["paper"]["Gt"])
    assert table[0] == ["schedule"] + [h for c in cols for h in (f"{c} (ours)", f"{c} (paper)")] + ["seeds"]
    body = {row[0]: row for row in table[1:]}
    for row in results["rows"]:
        got = body[row["label"]]
        for i, c in enumerate(cols):
            s = row["stats"][c]
            assert got[1 + 2 * i] == f"{s['mean']:.2f} ± {s['std']:.2f}", (row["label"], c)
            paper = results["paper"].get(row["label"], {}).get(c)
            assert got[2 + 2 * i] == (f"{paper:.2f}" if paper is not None else "–")
    for q in results["label_quality"]:
        assert body[q["label"]][1] == f"{q['scores'][cols[0]]:.2f}"
    conc = results["conclusions"]
    ratio = next(t for t in p.tables if t and t[0] == list(conc["px_over_proxies"]))
    assert ratio[1] == [f"{v:.3f}" for v in conc["px_over_proxies"].values()]
    assert p.facts["px_within_1_5x_of_proxies"] == ("yes" if conc["px_within_1_5x_of_proxies"] else "no")
    filtering = next(t for t in p.tables if t and t[0][1:] == list(conc["filtering"]["F1-All"]))
    assert filtering[1][0] == "F1-All"
    assert filtering[1][1] == f"{conc['filtering']['F1-All']['delta_masked_minus_plain']:.3f}"
    cells, sweep = [t for t in p.tables if t and "tail from step" in t[0]]  # results.json's, scarcity.json's
    assert len(cells) - 1 == len(results["cells"])
    assert len(sweep) - 1 == len(json.loads((TABLE / "scarcity.json").read_text(encoding="utf-8"))["cells"])
    first = results["cells"][0]
    assert cells[1][:4] == [first["label"], str(first["seed"]), "yes" if first["convergence"]["converged"] else "no",
                            str(first["convergence"]["tail_from"])]
    imgs = [v for t, k, v in p.refs if t == "img"]
    assert imgs == ["table2.png", "curves.png", "scarcity.png"]
    for name in imgs:
        assert (out / name).read_bytes() == (TABLE / name).read_bytes()
    assert f"distill reproduce table2 --preset {results['preset']} --out DIR" in (out / "index.html").read_text()


def test_sweep_folder_with_its_recipe(tmp_path):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    for name in ("scarcity.json", "scarcity.png"):
        shutil.copy(TABLE / name, sweep / name)
    (sweep / "scarcity_recipe.toml").write_text('[sweep]\ncounts = [8, 16]\n', encoding="utf-8")
    out = tmp_path / "page"
    r = run_cli("report", sweep, "--out", out)
    assert r.code == 0, r.stderr
    p = parse(out)
    sc = json.loads((sweep / "scarcity.json").read_text())
    points = table_with(p, "GT sequences")
    assert len(points) - 1 == len(sc["points"])
    s = sc["points"][0]["stats"]["F1-All"]
    assert points[1][2] == f"{s['mean']:.2f} ({s['min']:.2f}–{s['max']:.2f})"
    html = (out / "index.html").read_text()
    assert "counts = [8, 16]" in html and "scarcity_recipe.toml" in html


def test_anything_else_is_one_line_exit_1_or_2(tmp_path):
    """A missing PATH is a bad file (1); a file or a folder that is no label set, run or table is the wrong kind of
    input (2, as in every command)."""
    (tmp_path / "notes.txt").write_text("x")
    for path, code in ((tmp_path, 2), (tmp_path / "notes.txt", 2), (tmp_path / "missing", 1)):
        r = run_cli("report", path, "--out", tmp_path / "page")
        assert r.code == code, (path, r.code, r.stderr)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert not (tmp_path / "page").exists()


def test_the_page_goes_to_a_folder_of_its_own(tmp_path):
    table = tmp_path / "table"
    shutil.copytree(TABLE, table)
    r = run_cli("report", table, "--out", table)
    assert r.code == 2 and r.stderr.startswith("error: --out ") and len(r.stderr.splitlines()) == 1, r.stderr
    assert not (table / "index.html").exists()
    r = run_cli("report", table, "--out", table / "report")
    assert r.code == 0 and (table / "report" / "index.html").is_file(), r.stderr


def test_a_label_set_whose_tree_is_gone(tmp_path):
    """Labels copied away from their tree: the page says why nothing was scored and draws the labels alone."""
    from distill.synth import SynthConfig, generate_tree

    root = generate_tree(tmp_path / "kitti", SynthConfig(sequences=1, width=128, height=64, seed=2, frames=12))
    labels = tmp_path / "labels"
    assert run_cli("generate", "--root", root, "--split", "multiview", "--teacher", "opencv", "--out", labels,
                   "--sequences", "0", "--workers", "0").code == 0
    shutil.rmtree(root)
    out = tmp_path / "page"
    r = run_cli("report", labels, "--out", out, "--panels", "1")
    assert r.code == 0, r.stderr
    p = parse(out)
    assert f"Not scored: {root}: KITTI root folder does not exist" in (out / "index.html").read_text(encoding="utf-8")
    assert [v for t, k, v in p.refs if t == "img"] == ["sample_1.png"]
