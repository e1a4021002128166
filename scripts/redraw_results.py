"""Redraw the charts of results folders from their JSON (distill.reproduce.redraw):

    python scripts/redraw_results.py [--preset NAME] FOLDER...

--preset names the preset in the titles where the JSON names another (a study run under a shipped preset's name).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from distill.reproduce.redraw import redraw


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Redraw table2.png, curves.png and scarcity.png from their JSON.")
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--preset", default=None, help="the preset the titles name (default: the JSON's)")
    args = ap.parse_args(argv)
    for folder in args.folders:
        for path in redraw(folder, args.preset):
            print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
