"""``distill report PATH --out DIR``: a static page folder (index.html and its images, inline CSS, no script, no
external resource) for a label set, a training run, or a Table 2 / gt-scarcity folder, told apart by their contents.

One module per page kind (``labels``, ``run``, ``table``) over a small HTML writer (``html``). The package shares
layer 2 with ``distill.reproduce`` (docs/design.md): a label set's page scores labels with
``distill.generate.quality`` and a run's page reads checkpoints with ``distill.student.checkpoint``, both below it;
the table page reads the folder's files.
"""

from __future__ import annotations

from pathlib import Path

from distill.labels.errors import ConfigError, DataError, WrongKindError

KINDS = ("labels", "run", "table")


def kind_of(path: str | Path) -> str:
    """"labels" (a manifest/ folder), "run" (config.toml with val.jsonl or checkpoints) or "table" (results.json or
    scarcity.json); DataError naming ``path`` for anything else."""
    from distill.report.labels import is_label_set
    from distill.report.run import is_run
    from distill.report.table import is_table

    path = Path(path)
    if not path.exists():
        raise DataError(path, "does not exist")
    if not path.is_dir():
        raise WrongKindError(path, "not a folder: distill report takes a label set, a training run or a table "
                                   "folder")
    for kind, test in (("labels", is_label_set), ("run", is_run), ("table", is_table)):
        if test(path):
            return kind
    raise WrongKindError(path, "neither a label set (manifest/), a training run (config.toml with val.jsonl or "
                               "stage*.pt) nor a table folder (results.json or scarcity.json)")


def write_report(path: str | Path, out: str | Path, panels: int | None = None) -> dict:
    """Write ``OUT/index.html`` and its images for ``path``; returns {"kind", "index", "images"}.

    ``panels``: how many sample panels a label set's page draws (default ``labels.PANELS``)."""
    path, out = Path(path), Path(out)
    kind = kind_of(path)
    if out.resolve() == path.resolve():
        raise ConfigError(f"--out {out}: is PATH itself; the page goes to a folder of its own (e.g. {path / 'report'})")
    out.mkdir(parents=True, exist_ok=True)
    if kind == "labels":
        from distill.report.labels import PANELS, labels_page

        page = labels_page(path, out, PANELS if panels is None else panels)
    elif kind == "run":
        from distill.report.run import run_page

        page = run_page(path, out)
    else:
        from distill.report.table import table_page

        page = table_page(path, out)
    index = page.write()
    return {"kind": kind, "index": str(index), "images": page.images}
