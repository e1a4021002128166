"""One line per committed Table 2 (``RESULTS/table2_*/results.json``): where its student starts, its teacher, its
length and its headline scores; and the gt-scarcity points of chosen tables side by side. Overviews of the
committed results are read off the files, never typed in.

    python -m distill.reproduce.overview docs/results                       # every table, as docs/results.md shows it
    python -m distill.reproduce.overview docs/results table2_cpu_translations table2_cpu_translations_student
                                                                            # their gt-scarcity points
    python -m distill.reproduce.overview docs/results --headline table2_cpu_translations_student_1500
                                                                            # one table in full, as the README shows it
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from distill.reproduce.table import compare, markdown

HEADER = ("| table (`docs/results/`) | start | teacher | steps, lr0 | Gt F1 / D1 | Px F1 / D1 (F1 × its proxies) "
          "| Px→Gt F1 / D1 | Px→Gt − Gt F1 (p) | proxies F1 / D1 | best on F1 | cells converged |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|")


def _rate(lr: float) -> str:
    mantissa, exp = f"{lr:.1e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exp)}"


def _length(train: dict) -> str:
    """"1500, 8e-4 halved after 30/45/60 %" from a Gt cell's key (the official halvings when none are named)."""
    halv = train.get("halvings")
    where = "50/70/90" if halv is None else "/".join(f"{100 * h:g}" for h in halv)
    return f"{train['steps']}, {_rate(train['lr0'])} halved after {where} %"


def _pair(stats: dict | None) -> str:
    return "–" if stats is None else f"{stats['F1-All']['mean']:.2f} / {stats['D1-All']['mean']:.2f}"


def line(folder: str, r: dict) -> str:
    """The overview row of one results.json (``folder``: its folder's name)."""
    rows = {row["label"]: row["stats"] for row in r["rows"]}
    gt = next(c for c in r["cells"] if c["row"] == "gt")
    init = r["provenance"].get("init", {})
    start = f"`{init['shipped']}`" if "shipped" in init else "pre-trained in the run"
    kw = r["provenance"]["proxies"].get("teacher_kwargs", {})
    teacher = f"`{kw['weights']}`" if "weights" in kw else "OpenCV"
    q = r["label_quality"][0]["scores"]  # the proxies as labelled (a masked view, when there is one, follows)
    px = f"{_pair(rows['Px'])} ({rows['Px']['F1-All']['mean'] / q['F1-All']:.2f}×)"
    f1 = compare(r["rows"], "Px→Gt", "Gt").get("F1-All")
    vs = "–" if f1 is None else f"{f1['delta']:+.2f} ({f1['p']:.2g})"
    conv = r.get("converged")
    conv = f"{sum(conv.values())}/{len(conv)}" if conv else "not recorded"
    return (f"| {folder} | {start} | {teacher} | {_length(gt['key']['train'])} | {_pair(rows.get('Gt'))} | {px} "
            f"| {_pair(rows.get('Px→Gt'))} | {vs} | {q['F1-All']:.2f} / {q['D1-All']:.2f} "
            f"| {r['ranking']['F1-All']['ours']} | {conv} |")


def overview(results: Path) -> str:
    """The markdown table over every ``results/table2_*/results.json``, in folder order."""
    folders = sorted(p.parent for p in Path(results).glob("table2_*/results.json"))
    body = [line(f.name, json.loads((f / "results.json").read_text())) for f in folders]
    return "\n".join([HEADER, *body]) + "\n"


def scarcity(results: Path, folders: list[str]) -> str:
    """Gt and Px→Gt F1 / D1 (means over the seeds) against the number of GT sequences, a column pair per folder
    (``results/<folder>/scarcity.json``); "–" where a folder has no such point."""
    points = {}
    for f in folders:
        for pt in json.loads((Path(results) / f / "scarcity.json").read_text())["points"]:
            points[(f, pt["label"], pt["gt_count"])] = pt["stats"]
    counts = sorted({n for (_, _, n) in points})
    cols = [(f, label) for f in folders for label in ("Gt", "Px→Gt")]
    lines = ["| GT sequences | " + " | ".join(f"{label}, {f}" for f, label in cols) + " |",
             "|---:|" + "---|" * len(cols)]
    for n in counts:
        lines.append(f"| {n} | " + " | ".join(_pair(points.get((f, label, n))) for f, label in cols) + " |")
    return "\n".join(lines) + "\n"


def headline(results: Path, folder: str) -> str:
    """One table in full (``results/<folder>/results.json``): every row beside the paper's, Px→Gt against Gt with
    the permutation test's p, and the machine the table recorded."""
    r = json.loads((Path(results) / folder / "results.json").read_text())
    table = [ln for ln in markdown(r["rows"], r["label_quality"], "").splitlines() if ln.startswith("|")]
    vs = compare(r["rows"], "Px→Gt", "Gt")
    diffs = ", ".join(f"{col.split('-')[0]} {d['delta']:+.2f} (p {d['p']:.2g})" for col, d in vs.items())
    m = r["machine"]
    threads = m.get("torch_threads")
    per_process = f"{threads} torch thread{'' if threads == 1 else 's'} per process"
    machine = (f"Machine (`machine` in results.json): {m['cpu_model']}, {m['cpu_count']} cores "
               f"({', '.join(m.get('cpu_features') or ['no listed features'])}), {m['mem_gib']} GiB, "
               f"torch {m['torch']}, {per_process}, CUDA: {m.get('cuda') or 'none'}.")
    return "\n".join([*table, "", f"Px→Gt − Gt in points (exact permutation p over the seeds): {diffs}.", "",
                      machine]) + "\n"


def main(argv: list[str]) -> int:
    """``[RESULTS [FOLDER...]]`` → the overview, or the folders' gt-scarcity points; ``RESULTS --headline FOLDER``
    → that table in full. A missing or malformed results file is one line on stderr and exit 1."""
    where = Path(argv[0] if argv else "docs/results")
    try:
        if not where.is_dir():
            raise FileNotFoundError(2, "not a folder of results", str(where))
        if argv[1:2] == ["--headline"] and len(argv) == 3:
            sys.stdout.write(headline(where, argv[2]))
        else:
            sys.stdout.write(scarcity(where, argv[1:]) if len(argv) > 1 else overview(where))
    except OSError as e:
        print(f"error: {e.filename}: {e.strerror}", file=sys.stderr)
        return 1
    except (KeyError, ValueError, StopIteration) as e:
        print(f"error: {where}: a results file is not as `distill reproduce` writes it ({e!r})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
