"""The page of a training run (``distill train --out RUN``): the resolved config (RUN/config.toml), the learning
curves (RUN/curves.png, else drawn from RUN/val.jsonl), the final scores (val.jsonl's last record) and each
checkpoint's provenance (its metadata, read with ``distill.student.checkpoint.read_checkpoint``)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from distill.labels.errors import DataError
from distill.report.html import Page, text

CONFIG, VAL, CURVES = "config.toml", "val.jsonl", "curves.png"
CURVE_METRICS = ("D1-all", "D2-all", "Fl-all", "SF-all")


def is_run(path: Path) -> bool:
    return (path / CONFIG).is_file() and ((path / VAL).is_file() or any(path.glob("stage*.pt"))
                                          or (path / "state.pt").is_file())


def read_val(path: Path) -> list[dict]:
    """RUN/val.jsonl's records, in order (a torn last line, as a killed run leaves, is left out)."""
    if not path.is_file():
        return []
    records = []
    lines = path.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            if i == len(lines) - 1:
                break
            raise DataError(path, f"line {i + 1} is not JSON ({e})") from e
        if isinstance(rec, dict):
            records.append(rec)
    return records


def checkpoints(path: Path) -> list[Path]:
    """The run's checkpoints: stage*.pt and final.pt, and the .safetensors exports without a .pt beside them."""
    pts = sorted(path.glob("stage*.pt")) + ([path / "final.pt"] if (path / "final.pt").is_file() else [])
    exports = [p for p in sorted(path.glob("*.safetensors")) if not p.with_suffix(".pt").is_file()]
    return pts + exports


def _flat(prefix: str, value: object, out: list[tuple[str, object]]) -> None:
    if isinstance(value, dict) and value:
        for k, v in value.items():
            _flat(f"{prefix}.{k}" if prefix else str(k), v, out)
    else:
        out.append((prefix, value))


def _curves(page: Page, path: Path, records: list[dict]) -> None:
    if (path / CURVES).is_file():
        page.copy_image(path / CURVES, CURVES, f"held-out learning curves ({path / CURVES})")
        return
    if not records:
        page.p(f"No curves: {path} holds neither {CURVES} nor validation records in {VAL}.")
        return
    from distill.viz.curve_chart import curves_figure
    from distill.viz.figure import save_png

    metrics = tuple(m for m in CURVE_METRICS if any(m in r for r in records))
    label = str(records[-1].get("stage_name", "run"))
    fig = curves_figure([{"label": label, "colour": 0, "runs": [records]}], metrics,
                        f"Held-out learning curves: {len(records)} validations ({VAL})")
    save_png(fig, page.out / CURVES, description=f"drawn from {path / VAL}")
    page.image(CURVES, f"held-out learning curves, drawn from {path / VAL} ({CURVES} absent)")


def run_page(path: Path, out: Path) -> Page:
    """The page of the run folder ``path``; its curves go to ``out``."""
    records = read_val(path / VAL)
    config = (path / CONFIG).read_text(encoding="utf-8")
    run_section = _toml(path / CONFIG).get("run", {})
    lead = " · ".join([str(path)] + [f"{k} {run_section[k]}" for k in ("schedule", "preset", "variant", "seed")
                                     if k in run_section])
    page = Page(out, f"Training run: {path.name}", lead)
    page.section("final scores")
    if records:
        last = records[-1]
        scores = [(k, v) for k, v in last.items() if isinstance(v, int | float) and "-" in k]
        page.facts([("stage", f"{last.get('stage')} ({last.get('stage_name')})"), ("step", last.get("step")),
                    ("global step", last.get("global_step")), ("validations", len(records))])
        page.table(["metric", "held-out outliers (%)"], [[k, v] for k, v in scores])
        page.p(f"The last record of {VAL}: devkit outlier rates (> 3 px and > 5 %) on the validation sequences; all = "
               "occ GT, noc = non-occluded GT.", note=True)
    else:
        page.p(f"{path / VAL}: no validation records.")
    page.section("learning curves")
    _curves(page, path, records)
    page.section("checkpoints and their provenance")
    ckpts = checkpoints(path)
    if not ckpts:
        page.p(f"{path} holds no stage checkpoints (stage*.pt).")
    else:
        columns = [_provenance(ck, path) for ck in ckpts]
        keys = list(dict.fromkeys(k for col in columns for k in col))
        page.table(["", *(ck.name for ck in ckpts)], [[k, *(col.get(k, "–") for col in columns)] for k in keys])
        page.p("One column per checkpoint: its format, variant, size and sha256, then its provenance as "
               "distill.student.checkpoint stores it (the weights are not loaded into a model).", note=True)
    page.section("resolved config")
    page.p(f"{path / CONFIG}, as distill train resolved it; distill train --config {path / CONFIG} takes it back.")
    page.pre(config)
    return page


def _toml(path: Path) -> dict:
    """The TOML file ``path`` as a dict; {} when it does not parse (the page shows its text as it is)."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:
        import tomli as tomllib

    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        return {}


def _provenance(ck: Path, path: Path) -> dict[str, object]:
    """The facts of checkpoint ``ck``: format, variant, bytes, sha256, then its provenance (flattened)."""
    from distill.labels.shard import sha256_file
    from distill.student.checkpoint import read_checkpoint

    try:
        blob = read_checkpoint(ck)
    except DataError as e:
        return {"format": f"not readable: {e.problem}"}
    prov = dict(blob.get("provenance") or {})
    run_config = prov.pop("config", None)
    variant = blob.get("variant") or (blob.get("config") or {}).get("name")
    size = ck.stat().st_size
    out: dict[str, object] = {"format": f"{blob.get('format')} v{blob.get('version')}", "variant": variant,
                              "bytes": f"{size} ({size / 1e6:.1f} MB)", "sha256": sha256_file(ck)}
    flat: list[tuple[str, object]] = []
    _flat("", {k: v for k, v in prov.items() if not (k == "variant" and v == variant)}, flat)
    out.update((k, text(v) if isinstance(v, list | dict) else v) for k, v in flat)
    if run_config is not None:
        out["config"] = "the run's config (as in config.toml)" if _same_config(run_config, path) else text(run_config)
    return out


def _same_config(run_config: object, path: Path) -> bool:
    return bool(run_config) and _toml(path / CONFIG) == run_config
