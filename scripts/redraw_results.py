"""Redraw the charts of results folders from their JSON (distill.reproduce.redraw):

    python scripts/redraw_results.py docs/results/table2_*
"""

from __future__ import annotations

import sys
from pathlib import Path

from distill.reproduce.redraw import redraw


def main(folders: list[str]) -> int:
    if not folders:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    for folder in folders:
        for path in redraw(Path(folder)):
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
