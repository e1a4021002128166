"""``distill generate``: label a KITTI split with a teacher (or import GT) into HDF5 shards + a Parquet manifest."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from distill.cli._choices import Device, Split, resolve_device


def _teacher_runs_a_network(teacher: str, options: dict | None = None) -> bool:
    """Whether TEACHER (or an inner teacher its OPTIONS choose, ``flow=raft``) can use a GPU: weight-free sources
    (gt, opencv) run on the CPU only."""
    from distill.labels.errors import ConfigError
    from distill.teachers.registry import ALIASES, TEACHERS, describe_teacher, teacher_names

    try:
        names = teacher_names(teacher, options or {})
    except ConfigError:  # an unknown name: refused, with its message, by generate's checks
        names = [teacher]
    for name in names:
        name = ALIASES.get(name, name)
        if name not in TEACHERS:
            if ":" in name:  # module:Class may be a network
                return True
            continue
        info = describe_teacher(name)
        if not isinstance(info, str) and info.parameters > 0:
            return True
    return False


def _kv(items: list[str]) -> dict[str, str]:
    from distill.labels.errors import ConfigError

    out = {}
    for it in items:
        k, sep, v = it.partition("=")
        if not sep or not k:
            raise ConfigError(f"--teacher-option expects KEY=VALUE, got {it!r}")
        out[k] = v
    return out


def generate_cmd(
    root: Path = typer.Option(..., "--root", help="KITTI 2015 root (or a `distill synth` tree)."),
    split: Split = typer.Option(Split.MULTIVIEW, "--split", help="Which split's pairs to label."),
    teacher: str = typer.Option("opencv", "--teacher", help="A registered label source (`distill teachers list`: "
                                "gt (import the KITTI GT), opencv, netdef-sceneflow, ...) or module:Class."),
    out: Path = typer.Option(..., "--out", help="LABELS folder to write (shards/ and manifest/)."),
    sequences: str = typer.Option(None, "--sequences", help="Only these sequences, e.g. 0-159 or 1,4,7-9 "
                                  "(default: all)."),
    workers: int = typer.Option(1, "--workers", help="Local dask worker processes; 0 = in this process, "
                                "no dask."),
    scheduler: str = typer.Option(None, "--scheduler", help="tcp://HOST:PORT of an existing dask cluster."),
    device: Device = typer.Option(Device.AUTO, "--device", help="Where the teacher runs. auto: CUDA for a "
                                  "teacher with weights when this machine has a CUDA device, else cpu. With "
                                  "cuda, tasks go to workers that offer the GPU=1 resource."),
    batch_size: int = typer.Option(1, "--batch-size", help="Samples per teacher call."),
    shard_size: int = typer.Option(20, "--shard-size", help="Samples per shard (= per dask task)."),
    weights: Path = typer.Option(None, "--teacher-weights", help="Teacher weights file (netdef teachers: from "
                                 "`distill teachers import`; raft, raft-small, raft-stereo, raft-stereo-realtime: that "
                                 "file or the released .pth)."),
    teacher_option: list[str] = typer.Option([], "--teacher-option", help="KEY=VALUE passed to the teacher "
                                             "(repeatable): true/false, a number, text, or a TOML file for a "
                                             "config (opencv: config=FILE.toml). HEAD.KEY=VALUE goes to the inner "
                                             "teacher HEAD of flow-stereo, raft-stereo (flow) or compose (d1, d2, "
                                             "flow), e.g. flow.iters=12, flow.weights=FILE."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print the plan; write nothing."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace labels made with another config "
                                   "(of the selected samples; the plan lists them)."),
    drop_unselected: bool = typer.Option(False, "--drop-unselected", help="With --overwrite: also drop "
                                         "another config's labels outside --sequences (refused without it)."),
    store_images: bool = typer.Option(False, "--store-images", help="Also store the 4 input images in the "
                                      "shards (training then reads them from there)."),
    as_json: bool = typer.Option(False, "--json", help="Print the plan / summary as JSON."),
) -> None:
    """Label a KITTI split with a teacher (or import its GT) into a LABELS folder.

    A re-run resumes where the last one stopped; a finished run is a no-op.

    Exit codes: 0 ok, 1 bad data, 2 bad options or a conflicting config, 3 finished with failed samples.
    """
    from distill.errors import EXIT_FAILED_SAMPLES
    from distill.generate import GenerateConfig, generate
    from distill.kitti import parse_sequences
    from distill.labels.errors import ConfigError, DataError

    if workers and scheduler and workers != 1:
        raise ConfigError("use either --workers N or --scheduler ADDR, not both")
    kwargs = _kv(teacher_option)
    if weights is not None:
        if not weights.exists():
            raise DataError(weights, "does not exist (--teacher-weights)")
        kwargs["weights"] = str(weights)
    device = resolve_device(device, use_cuda=_teacher_runs_a_network(teacher, kwargs))
    cfg = GenerateConfig(root=root, split=split.value, teacher=teacher, out=out,
                         sequences=parse_sequences(sequences) if sequences else None, workers=workers,
                         scheduler=scheduler, device=device, batch_size=batch_size, shard_size=shard_size,
                         overwrite=overwrite, drop_unselected=drop_unselected, store_images=store_images,
                         dry_run=dry_run, teacher_kwargs=kwargs)
    res = generate(cfg, quiet=as_json)
    p = res.plan
    if dry_run:
        if as_json:
            typer.echo(json.dumps(p, indent=1))
        else:
            for k, v in p.items():
                typer.echo(f"{k:20s} {v}")
            typer.echo("dry run: nothing written")
        if p["refusal"]:
            raise ConfigError(p["refusal"])
        return
    summary = {**p, "labelled": res.done, "failed": res.failed, "bytes_written": res.written,
               "seconds": round(res.seconds, 2), "errors": res.errors[:20]}
    if as_json:
        typer.echo(json.dumps(summary, indent=1))
    elif res.nothing_to_do and not p["conflicting_configs"] and not res.failed:
        typer.echo(f"nothing to do: all {p['samples']} samples of {split} are labelled in {out}")
    else:
        typer.echo(f"labelled {res.done} samples ({res.failed} failed) into {p['shards']} shards, "
                   f"{res.written / 1e6:.1f} MB in {res.seconds:.1f} s")
        if p["replace"]:
            typer.echo(f"replaced {p['replace']} samples labelled with another configuration: {p['replace_ids']}")
        if p["drop"]:
            typer.echo(f"dropped {p['drop']} samples outside the selection (--drop-unselected): {p['drop_ids']}")
        for e in res.errors[:20]:
            typer.echo(f"failed: {e}", err=True)
    if res.failed:
        raise typer.Exit(EXIT_FAILED_SAMPLES)


def register(app: typer.Typer) -> None:
    app.command("generate")(generate_cmd)
