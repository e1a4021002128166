"""One shard task, as run on a dask worker (or in-process with --workers 0).

Reads each sample's four images, labels them in batches with the teacher (loaded once per worker
process and cached; a FileSource such as the GT import reads each sample's label files instead), writes
the shard atomically, and returns the manifest rows. A sample that fails (unreadable image, teacher error,
labels breaking the contract) becomes a ``failed`` row with its error; the others still land in the shard.
The client commits the rows only after the shard is in place.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from distill.generate.plan import SampleTask, ShardTask
from distill.labels.codec import quant_for
from distill.labels.errors import ConfigError
from distill.labels.faults import fault_point
from distill.labels.kitti_png import read_image
from distill.labels.manifest import inside
from distill.labels.memory import keep_freed_memory
from distill.labels.schema import Labels
from distill.labels.shard import IMAGE_KEYS, ShardEntry, sha256_file, write_shard
from distill.labels.tree import relative
from distill.teachers.base import reads_files
from distill.teachers.registry import get_teacher

_TEACHERS: dict[str, object] = {}  # per worker process: built once, reused by every task


@dataclass(frozen=True)
class TaskResult:
    """Rows for every sample of the task and the shard row (None when no sample succeeded)."""

    name: str
    rows: list[dict]
    shard: dict | None


def _limit_threads() -> None:
    """Keep freed arrays in this process's heap (distill.labels.memory), and apply the engine's per-worker thread
    share (DISTILL_WORKER_THREADS) to OpenCV and torch."""
    keep_freed_memory()
    share = os.environ.get("DISTILL_WORKER_THREADS")
    if not share:
        return
    import cv2

    cv2.setNumThreads(int(share))
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(int(share))


def load_teacher(name: str, kwargs: dict, device: str) -> object:
    """This worker process's instance of the label source ``name`` (teachers registry), built once and reused."""
    key = json.dumps([name, kwargs, device], sort_keys=True)
    if key not in _TEACHERS:
        _limit_threads()
        _TEACHERS[key] = get_teacher(name, device, **kwargs)
    return _TEACHERS[key]


def label_stats(labels: Labels) -> dict:
    """Per-component valid fraction and value range over valid pixels (manifest columns)."""
    out: dict = {"components": ",".join(labels.components())}
    for c in labels.components():
        v = labels.valid[c]
        out[f"valid_{c}"] = np.count_nonzero(v) / max(v.size, 1)
        arr = labels.get(c)
        # per channel: a masked copy of one H×W map is ~6x faster than masking the H×W×2 flow at once
        maps = {"u": arr[..., 0], "v": arr[..., 1]} if c == "flow" else {c: arr}
        for name, m in maps.items():
            vals = m[v]
            out[f"{name}_min"] = float(vals.min()) if vals.size else None
            out[f"{name}_max"] = float(vals.max()) if vals.size else None
    quant = {}
    for name, arr in labels.arrays().items():
        q = quant_for(name, arr)
        quant[name] = [q.dtype, q.scale, q.offset]
    out["quant"] = json.dumps(quant, sort_keys=True)
    return out


_SHA: dict[tuple[str, int, int], str] = {}  # (path, size, mtime_ns) -> sha256: consecutive samples share frames


def input_sha256(s: SampleTask) -> str:
    """JSON {image: sha256} of the sample's input files (those that can be read), the content identity that
    ``manifest verify --hash`` compares (distill.labels.tree). Each file is hashed once per process."""
    out = {}
    for k in IMAGE_KEYS:
        path = getattr(s, k)
        try:
            st = os.stat(path)
            key = (path, st.st_size, st.st_mtime_ns)
            if key not in _SHA:
                _SHA[key] = sha256_file(path)
            out[k] = _SHA[key]
        except OSError:
            continue
    return json.dumps(out, sort_keys=True)


def _base_row(task: ShardTask, s: SampleTask, device: str | None = None) -> dict:
    """A sample's row before its outcome; image paths relative to the KITTI root (distill.labels.tree), ``device``
    where it was labelled (None: nothing ran)."""
    p = task.provenance
    return {
        "sample_id": s.sample_id, "split": s.split, "seq": s.seq, "t": s.t, "source": p.source,
        "kitti_root": task.kitti_root, **{k: relative(getattr(s, k), task.kitti_root) for k in IMAGE_KEYS},
        "inputs": s.inputs, "input_sha256": input_sha256(s), "height": s.height, "width": s.width, "teacher": p.teacher,
        "teacher_version": p.teacher_version, "weights_sha256": p.weights_sha256, "config_hash": p.config_hash,
        "run_key": p.run_key, "code_version": p.code_version, "codec": p.codec, "device": device,
        "worker": f"{socket.gethostname()}:{os.getpid()}", "status": "failed", "error": None,
    }


def ran_on(teacher: object) -> str:
    """The device a label source actually runs on, as its info() reports it (the OpenCV teacher and the GT
    source stay on the CPU whatever was asked), with the CUDA index made explicit."""
    dev = str(teacher.info().device)  # type: ignore[attr-defined]
    torch = sys.modules.get("torch")
    if dev == "cuda" and torch is not None and torch.cuda.is_available():
        dev = f"cuda:{torch.cuda.current_device()}"
    return dev


def _err(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}"


def _label_batch(teacher, batch: list[tuple[SampleTask, dict]]) -> list[Labels | BaseException]:
    """Teacher on one same-size batch; on a batch error, each sample alone (so one bad sample fails alone)."""
    stacks = [np.stack([imgs[k] for _, imgs in batch]) for k in IMAGE_KEYS]
    try:
        out = teacher.predict(*stacks)
        if len(out) != len(batch):
            raise RuntimeError(f"teacher returned {len(out)} labels for {len(batch)} samples")
        return list(out)
    except Exception as e:  # noqa: BLE001  (recorded per sample below)
        if len(batch) == 1:
            return [e]
    res: list[Labels | BaseException] = []
    for item in batch:
        res.extend(_label_batch(teacher, [item]))
    return res


class _ImageCache:
    """Decoded input images of the last sample read.

    Consecutive multiview samples share a frame pair (sample t reads frames t and t+1, sample t+1 reads
    t+1 and t+2), so keeping the last sample's four images halves the PNG decoding (~15 ms per 1242×375
    image). Used from the one prefetch thread only; the arrays are shared between samples and never written.
    """

    def __init__(self) -> None:
        self.images: dict[str, np.ndarray] = {}  # path -> image

    def read(self, s: SampleTask) -> dict[str, np.ndarray]:
        out = {k: self.images.get(getattr(s, k)) for k in IMAGE_KEYS}
        out = {k: read_image(getattr(s, k)) if img is None else img for k, img in out.items()}
        self.images = {getattr(s, k): img for k, img in out.items()}
        return out


def check_same_source(teacher: object, task: ShardTask) -> None:
    """ConfigError unless this process's label source is the one the client planned with: the same version, weights
    sha256 and config hash, and the same distill version. A worker on another host builds the teacher from its own
    files and environment (--teacher-weights at that path, $DISTILL_NETDEF_WEIGHTS, its installed distill), and
    labels made with other weights would be committed under the client's provenance."""
    from distill.version import __version__

    p, info = task.provenance, teacher.info()  # type: ignore[attr-defined]
    mine = {"teacher version": info.version, "weights sha256": info.weights_sha256,
            "config hash": teacher.config_hash(), "distill version": __version__}  # type: ignore[attr-defined]
    client = {"teacher version": p.teacher_version, "weights sha256": p.weights_sha256,
              "config hash": p.config_hash, "distill version": p.code_version}
    differ = [f"{k} {mine[k]} (client: {client[k]})" for k in mine if mine[k] != client[k]]
    if differ:
        raise ConfigError(f"worker {socket.gethostname()}:{os.getpid()} builds {p.teacher} with another "
                          f"{'; '.join(differ)}: every worker must read the same weights file at the same path and "
                          "run the same distill as the client (docs/cluster.md)")


def run_shard(task: ShardTask) -> TaskResult:
    """Label and write one shard; never raises for a per-sample problem (a worker whose label source differs from
    the client's raises ConfigError: the task fails, nothing is labelled)."""
    t_start = time.perf_counter()
    teacher = load_teacher(task.provenance.teacher, dict(task.teacher_kwargs), task.device)
    check_same_source(teacher, task)
    from_files = reads_files(teacher)
    device = ran_on(teacher)
    rows = {s.sample_id: _base_row(task, s, device) for s in task.samples}
    results: dict[str, tuple[Labels, dict | None, float]] = {}
    read_images = task.store_images or not from_files

    def label(batch: list[tuple[SampleTask, dict]]) -> None:
        t0 = time.perf_counter()
        out = _label_batch(teacher, batch)
        fault_point("teacher")
        dt = (time.perf_counter() - t0) / len(batch)
        for (s, imgs), lab in zip(batch, out, strict=True):
            try:
                if isinstance(lab, BaseException):
                    raise lab
                lab.validate(task.provenance.teacher)
                results[s.sample_id] = (lab, imgs if task.store_images else None, dt)
            except Exception as e:  # noqa: BLE001
                rows[s.sample_id]["error"] = _err(e)

    # The next samples' images decode on a thread while the teacher runs (cv2 releases the GIL), so the
    # PNG decoding (~15 ms per full-size image) does not add to the teacher's time. Batches hold one image size.
    pending: dict[tuple, list[tuple[SampleTask, dict]]] = {}
    with ThreadPoolExecutor(max_workers=1) as pool:
        cache = _ImageCache()
        reads = [(s, pool.submit(cache.read, s) if read_images else None) for s in task.samples]
        for s, fut in reads:
            try:
                imgs = fut.result() if fut is not None else {}
                if from_files:
                    t0 = time.perf_counter()
                    lab = teacher.read_files(s.gt).validate(task.provenance.teacher)
                    results[s.sample_id] = (lab, imgs or None, time.perf_counter() - t0)
                    continue
                shapes = {a.shape for a in imgs.values()}
                if len(shapes) != 1:
                    raise ValueError(f"the four images differ in size: {sorted(shapes)}")
            except Exception as e:  # noqa: BLE001
                rows[s.sample_id]["error"] = _err(e)
                continue
            group = pending.setdefault(imgs["l1"].shape, [])
            group.append((s, imgs))
            if len(group) == task.batch_size:
                label(pending.pop(imgs["l1"].shape))
    for group in pending.values():
        label(group)
    ok = [s for s in task.samples if s.sample_id in results]
    shard_row = None
    if ok:
        entries = [ShardEntry(s.sample_id, results[s.sample_id][0], results[s.sample_id][1]) for s in ok]
        info = write_shard(inside(task.labels_dir, task.shard), entries, task.filters)
        shard_row = {"shard": task.shard, "sha256": info.sha256, "bytes": info.bytes, "samples": info.samples,
                     "codec": info.codec}
        for k, s in enumerate(ok):
            lab, _, dt = results[s.sample_id]
            h, w = lab.shape
            rows[s.sample_id].update(label_stats(lab), status="ok", shard=task.shard, shard_index=k,
                                     seconds_teacher=dt, height=h, width=w, clipped=sum(info.clipped[k].values()))
    total = (time.perf_counter() - t_start) / max(len(task.samples), 1)
    for r in rows.values():
        r["seconds_total"] = total
    return TaskResult(task.name, list(rows.values()), shard_row)
