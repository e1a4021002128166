"""What a ``distill generate`` run will do: its config, the run key, and the shard tasks still to run.

The manifest on disk (never the scheduler) says what is done: a sample is done when its row is ``ok``,
has this run's key and the same input file identities (size, mtime) as now. Everything else is split
into shard tasks of ``shard_size`` samples, each with a deterministic name (and dask key) built from
the run key and the ids it holds.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from distill.checks import ranged
from distill.labels.codec import DEFAULT_FILTERS, Filters
from distill.labels.errors import ConfigError
from distill.labels.shard import IMAGE_KEYS

# Bytes per pixel of a sample's labels in a shard (docs/generation.md): a teacher's dense labels (measured on
# opencv's), the sparse ones a FileSource reads (KITTI GT), the four stored images; used only for the dry-run
# estimate before any shard of the run exists.
EST_BYTES_PER_PIXEL = {"teacher": 4.6, "files": 2.2, "images": 8.5}
# bytes per pixel of one sample in a teacher call: its 4 RGB images as float32 (48) and the labels (disparities
# and flow, 4 float32: 16); the teacher's own working memory comes on top
BATCH_BYTES_PER_PX = 64


# GenerateConfig's numbers as `distill generate` spells them
OPTIONS = {"workers": "--workers", "batch_size": "--batch-size", "shard_size": "--shard-size"}


@dataclass(frozen=True)
class GenerateConfig:
    """Every option of ``distill generate`` (paths as given; validated by :func:`check_config`; each number's
    range is its field's)."""

    root: Path
    split: str
    teacher: str
    out: Path
    sequences: tuple[int, ...] | None = None
    workers: int = ranged(1, 0, 256)  # 0 = in-process, no dask
    scheduler: str | None = None  # tcp://HOST:PORT of an existing dask cluster
    device: str = "cpu"
    batch_size: int = ranged(1, 1, 256)  # samples per teacher call
    shard_size: int = ranged(20, 1, 100_000)
    overwrite: bool = False
    drop_unselected: bool = False  # with overwrite: also drop other configs' labels outside the selection
    store_images: bool = False
    dry_run: bool = False
    retries: int = ranged(2, 0, 100)
    teacher_kwargs: Mapping[str, str] = field(default_factory=dict)  # e.g. weights=PATH
    filters: Filters = DEFAULT_FILTERS


def check_config(cfg: GenerateConfig) -> None:
    """ConfigError for impossible option values or combinations."""
    import distill.checks as _checks

    _checks.check_fields(GenerateConfig, {k: getattr(cfg, k) for k in OPTIONS}, OPTIONS)
    if cfg.drop_unselected and not cfg.overwrite:
        raise ConfigError("--drop-unselected goes with --overwrite (it drops what overwriting would leave)")
    # with --scheduler the GPUs are the remote workers' (the engine checks their GPU resource)
    _checks.device(cfg.device, "--device", local=not cfg.scheduler)
    _checks.out_dir(cfg.out, "--out")
    if cfg.scheduler:
        check_scheduler(cfg.scheduler)
    from distill.teachers.registry import check_labels, check_options

    check_labels(cfg.teacher, cfg.split)
    check_options(cfg.teacher, dict(cfg.teacher_kwargs))


_ADDRESS = re.compile(r"(?:(tcp|tls|ucx|ws|wss)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})")


def check_scheduler(address: str) -> None:
    """ConfigError unless ``address`` reads as a dask scheduler address, [PROTOCOL://]HOST:PORT."""
    m = _ADDRESS.fullmatch(address)
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise ConfigError(f"--scheduler {address!r}: not a dask scheduler address (expected tcp://HOST:PORT)")


@dataclass(frozen=True)
class Provenance:
    """Who labels: recorded in every row; ``run_key`` identifies a labelling configuration."""

    source: str
    teacher: str
    teacher_version: str
    weights_sha256: str | None
    config_hash: str
    codec: str
    store_images: bool
    code_version: str

    @property
    def run_key(self) -> str:
        blob = json.dumps([self.source, self.teacher_version, self.weights_sha256, self.config_hash, self.codec,
                           self.store_images], sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SampleTask:
    """One sample as a worker needs it: plain strings only (pickles small, no discovery import)."""

    sample_id: str
    split: str
    seq: int
    t: int
    l1: str
    r1: str
    l2: str
    r2: str
    gt: Mapping[str, str]
    inputs: str  # JSON {image: [bytes, mtime_ns]}
    width: int | None = None
    height: int | None = None


@dataclass(frozen=True)
class ShardTask:
    """One dask task: label these samples and write them as one shard at ``labels_dir / shard``."""

    name: str
    shard: str  # relative to LABELS
    labels_dir: str
    kitti_root: str  # absolute; the rows' image paths are relative to it
    samples: tuple[SampleTask, ...]
    provenance: Provenance
    teacher_kwargs: Mapping[str, str]
    device: str
    batch_size: int
    filters: Filters
    store_images: bool


def input_identity(paths: Mapping[str, Path]) -> str:
    """JSON {name: [bytes, mtime_ns]} of the input files (missing files get [-1, -1])."""
    out = {}
    for k, p in paths.items():
        try:
            st = Path(p).stat()
            out[k] = [st.st_size, st.st_mtime_ns]
        except OSError:
            out[k] = [-1, -1]
    return json.dumps(out, sort_keys=True)


def sample_task(s: object) -> SampleTask:
    """A discovery Sample (distill.kitti) → SampleTask."""
    paths = {k: Path(getattr(s, k)) for k in IMAGE_KEYS}
    size = getattr(s, "size", None)
    return SampleTask(
        sample_id=s.sample_id, split=s.split, seq=int(s.seq), t=int(s.t),  # type: ignore[attr-defined]
        **{k: str(v) for k, v in paths.items()},
        gt={k: str(v) for k, v in (getattr(s, "gt", None) or {}).items()},
        inputs=input_identity(paths),
        width=size[0] if size else None, height=size[1] if size else None,
    )


def check_batch_memory(tasks: Sequence[ShardTask], batch_size: int) -> None:
    """ConfigError naming --batch-size when one teacher call over the largest images of ``tasks`` would not fit in
    this machine's memory (samples of unknown size are not counted)."""
    from distill.machine import memory_bytes

    px = max((t.width * t.height for task in tasks for t in task.samples if t.width and t.height), default=0)
    batch = min(batch_size, max((len(task.samples) for task in tasks), default=0))
    need, have = batch * px * BATCH_BYTES_PER_PX, memory_bytes()
    if have is not None and need > have:
        most = have // (px * BATCH_BYTES_PER_PX)
        raise ConfigError(f"--batch-size {batch_size}: {batch} samples of {px} px need {need / 2**30:.3g} GiB, more "
                          f"than this machine's memory ({have / 2**30:.3g} GiB): at most {most}")


def shard_tasks(todo: Sequence[SampleTask], cfg: GenerateConfig, prov: Provenance) -> list[ShardTask]:
    """Group samples (sorted by id) into shards of ``cfg.shard_size`` with deterministic names."""
    todo = sorted(todo, key=lambda s: s.sample_id)
    kitti_root = str(Path(cfg.root).expanduser().resolve())  # as discovery resolves it: rows store paths under it
    tasks = []
    for i in range(0, len(todo), cfg.shard_size):
        group = tuple(todo[i:i + cfg.shard_size])
        digest = hashlib.sha256("\n".join([prov.run_key, *(s.sample_id for s in group)]).encode()).hexdigest()[:10]
        first = group[0]
        name = f"{prov.source}-{first.seq:06d}_{first.t:02d}-{digest}"
        tasks.append(ShardTask(
            name=name, shard=f"shards/{cfg.split}/{name}.h5", labels_dir=str(cfg.out), kitti_root=kitti_root,
            samples=group, provenance=prov, teacher_kwargs=dict(cfg.teacher_kwargs), device=cfg.device,
            batch_size=cfg.batch_size, filters=cfg.filters, store_images=cfg.store_images))
    return tasks


def estimate_bytes(tasks: Sequence[ShardTask], per_sample: float | None, from_files: bool, store_images: bool) -> int:
    """Bytes the tasks will write: from this run's committed shards when any, else from the measured rate
    (``from_files``: the labels of a FileSource)."""
    total = 0.0
    for t in tasks:
        for s in t.samples:
            if per_sample is not None:
                total += per_sample
                continue
            px = (s.width or 1242) * (s.height or 375)
            total += px * (EST_BYTES_PER_PIXEL["files" if from_files else "teacher"]
                           + (EST_BYTES_PER_PIXEL["images"] if store_images else 0.0))
    return int(total)
