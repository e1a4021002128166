"""Where shard tasks run: in-process (--workers 0), a LocalCluster on 127.0.0.1, or --scheduler ADDR.

One dask task per shard with a deterministic key (``distill-<shard name>``), dask retries for lost
workers, a ``GPU`` resource per task with --device cuda, and a clear ConfigError (instead of waiting
forever) when no worker can run the tasks. Results are handed to ``on_result`` as they complete.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

from distill.generate.plan import GenerateConfig, ShardTask
from distill.generate.worker import TaskResult, run_shard
from distill.labels.errors import ConfigError, DataError, WriteError

WAIT_WORKERS_S = 60


def where(cfg: GenerateConfig) -> str:
    """Words for the dry-run plan: where the tasks will run."""
    if cfg.workers == 0 and not cfg.scheduler:
        return f"in-process (no dask), device {cfg.device}"
    if cfg.scheduler:
        return f"dask scheduler {cfg.scheduler}, device {cfg.device}"
    return f"dask LocalCluster on 127.0.0.1, {cfg.workers} worker process(es) × 1 thread, device {cfg.device}"


def _cuda_count() -> int:
    try:
        import torch

        return torch.cuda.device_count()
    except ImportError:
        return 0


@contextmanager
def _client(cfg: GenerateConfig) -> Iterator[object]:
    from distributed import Client, LocalCluster

    cuda = cfg.device.startswith("cuda")
    if cfg.scheduler:
        try:
            client = Client(cfg.scheduler, timeout="15s")
        except (OSError, ValueError) as e:  # ValueError: an address dask cannot parse
            raise ConfigError(f"--scheduler {cfg.scheduler}: cannot reach the dask scheduler ({e})") from e
        with client:
            try:
                client.wait_for_workers(1, timeout=WAIT_WORKERS_S)
            except TimeoutError as e:
                raise ConfigError(f"dask scheduler {cfg.scheduler} has no workers after {WAIT_WORKERS_S} s") from e
            if cuda:
                workers = client.scheduler_info(n_workers=-1)["workers"].values()
                if not any(w.get("resources", {}).get("GPU", 0) >= 1 for w in workers):
                    raise ConfigError(f"--device cuda: no worker of {cfg.scheduler} offers the GPU resource "
                                      "(start GPU workers with `dask worker ADDR --resources GPU=1`)")
            yield client
        return
    n = cfg.workers
    if cuda:
        gpus = _cuda_count()
        if gpus == 0:
            raise ConfigError("--device cuda: this machine has no CUDA device (use --device cpu, or --scheduler "
                              "with GPU workers)")
        n = min(n, gpus)
    # Each worker process gets its share of the cores for its math libraries: n processes that each start a
    # pool as wide as the machine oversubscribe it (2 OpenCV workers on 2 cores ran the teacher 1.7x slower).
    share = str(max(1, (os.cpu_count() or 1) // max(n, 1)))
    with worker_environ(share), \
            LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                         env={"DISTILL_WORKER_THREADS": share, "OMP_NUM_THREADS": share},
                         # A random loopback port: a fixed 8787 clashes when two runs share a host.
                         dashboard_address="127.0.0.1:0", resources={"GPU": 1} if cuda else None) as cluster, \
            Client(cluster) as client:
        yield client


# dask defaults that cost the teacher CPU on a worker that is busy with one long task: the statistical profiler
# samples every thread's stack each 10 ms under the GIL, the event-loop tick runs each 20 ms, the memory and
# system monitors each 100/500 ms, the GIL monitor each 1 ms. benchmarks/bench_dask_worker.py times the opencv
# teacher in a bare process and in a worker with dask's defaults and with these (docs/generation.md).
QUIET_WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "1s",
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
}


@contextmanager
def worker_environ(share: str) -> Iterator[None]:
    """The environment and dask config of the LocalCluster's workers; this process's environment is restored.

    dask's default ``pre-spawn-environ`` sets MALLOC_TRIM_THRESHOLD_=65536, which also pins glibc's mmap
    threshold: every large array is then a fresh mmap with its page faults, and the opencv teacher ran
    1.41x slower in a worker (1.28 s against 0.91 s per 1242x375 sample). It is unset here; the math
    libraries get the worker's share of the cores instead of dask's 1; QUIET_WORKER_CONFIG turns down the
    worker's background activity. The nanny writes the environment into ``os.environ`` of this process
    before it spawns; it is restored afterwards.
    """
    import dask

    saved = dict(os.environ)
    env = {"MALLOC_TRIM_THRESHOLD_": None, "OMP_NUM_THREADS": share, "MKL_NUM_THREADS": share,
           "OPENBLAS_NUM_THREADS": share}
    cfg = {**{f"distributed.nanny.pre-spawn-environ.{k}": v for k, v in env.items()}, **QUIET_WORKER_CONFIG}
    try:
        with dask.config.set(cfg):
            yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


def execute(tasks: Sequence[ShardTask], cfg: GenerateConfig, on_result: Callable[[TaskResult], None]) -> None:
    """Run every task; each TaskResult (or a failure of the whole task) reaches ``on_result`` once.

    A lost scheduler (``--scheduler``: the LocalCluster's lives in this process) cancels the futures it held:
    their outcome is unknown, so nothing is committed for them (the samples stay to do, and a shard a worker
    may have renamed into place is an orphan that the next run removes), and a DataError naming the label set
    and the scheduler ends the run once the results that did arrive are committed.
    """
    if cfg.workers == 0 and not cfg.scheduler:
        for t in tasks:
            on_result(_guarded(t))
        return
    refused = _run_distributed(tasks, cfg, on_result)
    if refused is not None:
        raise refused


def _run_distributed(tasks: Sequence[ShardTask], cfg: GenerateConfig,
                     on_result: Callable[[TaskResult], None]) -> WriteError | None:
    from distributed import as_completed

    resources = {"GPU": 1} if cfg.device.startswith("cuda") else None
    lost = 0
    refused: WriteError | None = None
    with _client(cfg) as client:
        futures = {client.submit(_run_remote, t, key=f"distill-{t.name}", retries=cfg.retries, pure=False,
                                 resources=resources): t for t in tasks}
        for fut in as_completed(futures):
            task = futures[fut]
            if fut.status == "finished" and isinstance(fut.result(), WriteError):  # the disk, not the samples
                refused = refused or fut.result()
            elif fut.status == "finished":
                on_result(fut.result())
            elif fut.status == "cancelled":  # nothing here cancels a future: the scheduler is gone
                lost += len(task.samples)
            else:
                on_result(failed_result(task, fut.exception()))
            fut.release()
        if lost:  # closing a client whose scheduler died logs the cancelled reconnect as an ERROR traceback
            logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    if lost:
        raise DataError(cfg.out, f"lost the dask scheduler {cfg.scheduler or '(LocalCluster)'} mid-run: {lost} "
                                 "samples were not labelled (the finished shards are committed); run the same "
                                 "command again")
    return refused


def _run_remote(task: ShardTask) -> TaskResult | WriteError:
    """run_shard on a dask worker; a refused write is returned, not raised (dask logs a raised one with its
    traceback), and ends the run once the other tasks' results are committed."""
    try:
        return run_shard(task)
    except WriteError as e:
        return e


def _guarded(task: ShardTask) -> TaskResult:
    try:
        return run_shard(task)
    except WriteError:  # a refused write ends the run: no sample failed
        raise
    except Exception as e:  # noqa: BLE001  (a whole-task failure: every sample recorded as failed)
        return failed_result(task, e)


def failed_result(task: ShardTask, exc: BaseException | None) -> TaskResult:
    """Every sample of ``task`` failed with ``exc`` (e.g. the shard could not be written, a worker died)."""
    from distill.generate.worker import _base_row

    rows = []
    for s in task.samples:
        r = _base_row(task, s)
        r["error"] = f"task failed: {type(exc).__name__}: {exc}"
        rows.append(r)
    return TaskResult(task.name, rows, None)
