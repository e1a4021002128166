"""scripts/check_report_browser.py in a real browser: a report page opens from the file system in headless Chromium
with every image decoded and nothing logged, and the check fails on a page with a missing image or a console error.
Skipped where no ``chromium`` is on PATH (``apt-get install chromium``)."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

from tests.conftest import run_cli

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(shutil.which("chromium") is None, reason="no chromium on PATH")


def _script():
    spec = importlib.util.spec_from_file_location("check_report_browser", REPO / "scripts" / "check_report_browser.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_table_page_renders_in_chromium(tmp_path):
    check = _script()
    out = tmp_path / "page"
    assert run_cli("report", REPO / "docs" / "results" / "table2_cpu", "--out", out).code == 0
    res = check.check(out, tmp_path / "shot.png")
    assert res["ok"], res
    assert res["probe_ran"] and res["images"] == res["images_loaded"] == 3 and res["broken_images"] == []
    assert res["console_errors"] == [] and res["external"] == []
    assert res["image_sizes"]["table2.png"] != "0x0" and res["page_height_px"] > 2000
    assert (tmp_path / "shot.png").read_bytes()[:4] == b"\x89PNG"
    assert check.main([str(out)]) == 0

    (out / "curves.png").unlink()  # a broken image
    bad = check.check(out)
    assert not bad["ok"] and bad["broken_images"] == ["curves.png"] and bad["images_loaded"] == 2
    assert check.main([str(out)]) == 1

    shutil.copy(REPO / "docs" / "results" / "table2_cpu" / "curves.png", out / "curves.png")
    page = (out / "index.html").read_text(encoding="utf-8")
    (out / "index.html").write_text(page.replace("</body>", "<script>console.error('boom')</script></body>"),
                                    encoding="utf-8")
    logged = check.check(out)
    assert not logged["ok"] and any("boom" in e for e in logged["console_errors"])
