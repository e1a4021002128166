"""``distill generate``: label a KITTI split with a teacher (or import GT) into HDF5 shards + a Parquet manifest."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def _kv(items: list[str]) -> dict[str, str]:
    from manifests.errors import ConfigError

    out = {}
    for it in items:
        k, sep, v = it.partition("=")
        if not sep or not k:
            raise ConfigError(f"--teacher-option expects KEY=VALUE, got {it!r}")
        out[k] = v
    return out


def register(app: typer.Typer) -> None:
    @app.command("generate")
    def generate_cmd(
        root: Path = typer.Option(..., "--root", help="KITTI 2015 root (or a `distill synth` tree)."),
        split: str = typer.Option("multiview", "--split", help="training | testing | multiview | multiview-testing"),
        teacher: str = typer.Option("opencv", "--teacher", help="registered teacher name, `gt` (GT import), "
                                    "or module:Class"),
        out: Path = typer.Option(..., "--out", help="LABELS folder (shards/ and manifest/)."),
        sequences: str = typer.Option(None, "--sequences", help="e.g. 0-159 or 1,4,7-9 (default: all)."),
        workers: int = typer.Option(1, "--workers", help="LocalCluster worker processes; 0 = in-process, no dask."),
        scheduler: str = typer.Option(None, "--scheduler", help="tcp://HOST:PORT of an existing dask cluster."),
        device: str = typer.Option("cpu", "--device", help="cpu | cuda[:i] (GPU tasks need GPU=1 workers)."),
        batch_size: int = typer.Option(1, "--batch-size", help="samples per teacher.predict call."),
        shard_size: int = typer.Option(20, "--shard-size", help="samples per shard (= per dask task)."),
        weights: Path = typer.Option(None, "--weights", help="teacher weights file (netdef teachers)."),
        teacher_option: list[str] = typer.Option([], "--teacher-option", help="KEY=VALUE passed to the teacher."),
        dry_run: bool = typer.Option(False, "--dry-run", help="print the plan; write nothing."),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace labels made with another config."),
        store_images: bool = typer.Option(False, "--store-images", help="also store the 4 input images."),
        as_json: bool = typer.Option(False, "--json", help="print the plan/summary as JSON."),
    ) -> None:
        """Label SPLIT with TEACHER into LABELS; a re-run resumes, a finished run is a no-op.

        Exit codes: 0 ok, 1 bad data, 2 bad options or a conflicting config, 3 finished with failed samples.
        """
        from distill.errors import EXIT_FAILED_SAMPLES
        from distill.generate import GenerateConfig, generate
        from distill.kitti import parse_sequences
        from manifests.errors import ConfigError

        if workers and scheduler and workers != 1:
            raise ConfigError("use either --workers N or --scheduler ADDR, not both")
        kwargs = _kv(teacher_option)
        if weights is not None:
            kwargs["weights"] = str(weights)
        cfg = GenerateConfig(root=root, split=split, teacher=teacher, out=out,
                             sequences=parse_sequences(sequences) if sequences else None, workers=workers,
                             scheduler=scheduler, device=device, batch_size=batch_size, shard_size=shard_size,
                             overwrite=overwrite, store_images=store_images, dry_run=dry_run,
                             teacher_kwargs=kwargs)
        res = generate(cfg, quiet=as_json)
        p = res.plan
        if dry_run:
            if as_json:
                typer.echo(json.dumps(p, indent=1))
            else:
                for k, v in p.items():
                    typer.echo(f"{k:20s} {v}")
                typer.echo("dry run: nothing written")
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
            for e in res.errors[:20]:
                typer.echo(f"failed: {e}", err=True)
        if res.failed:
            raise typer.Exit(EXIT_FAILED_SAMPLES)
