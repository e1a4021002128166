"""The wheel holds exactly the package: distill/ (its code, py.typed, the shipped students, the recipes) and its
dist-info, nothing else of the repository.

Built from a copy of what the wheel is made of (pyproject.toml, README.md, LICENSE, distill/), so setuptools'
build/ folder never lands in the working tree, and without build isolation (the test extras hold setuptools), so no
package index is asked.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    pytest.importorskip("setuptools", minversion="77")  # the build-system's (pyproject.toml)
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(REPO / name, src / name)
    shutil.copytree(REPO / "distill", src / "distill", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(base / "dist"), str(src)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    (path,) = (base / "dist").glob("distill-*.whl")
    return zipfile.ZipFile(path)


def test_the_wheel_holds_the_package_alone(wheel):
    from distill.version import __version__

    tops = {n.split("/", 1)[0] for n in wheel.namelist()}
    assert tops == {"distill", f"distill-{__version__}.dist-info"}


def test_the_wheel_holds_the_package_data(wheel):
    from distill.student.pretrained import HERE, records

    names = set(wheel.namelist())
    assert "distill/py.typed" in names
    for record in records():
        for suffix in (".pt", ".json"):
            member = f"distill/student/pretrained/{record}{suffix}"
            assert wheel.read(member) == (HERE / f"{record}{suffix}").read_bytes()  # the very bytes
    recipes = sorted(p.relative_to(REPO).as_posix() for p in (REPO / "distill" / "recipes").rglob("*.toml"))
    assert "distill/recipes/train/demo.toml" in recipes and set(recipes) <= names
    code = sorted(p.relative_to(REPO).as_posix() for p in (REPO / "distill").rglob("*.py"))
    assert set(code) <= names
