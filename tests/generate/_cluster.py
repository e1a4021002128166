"""A dask cluster of separate processes, as on a cluster: `dask scheduler` and `dask worker` CLIs, all started (and
ended) by the test that owns it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
WAIT_S = 60


def _env(**extra: str) -> dict:
    e = {k: v for k, v in os.environ.items() if not k.startswith("DISTILL_FAULT")}
    e.update(PYTHONPATH=str(REPO), OMP_NUM_THREADS="1", **extra)
    return e


def wait_until(check, timeout: float = WAIT_S, what: str = "the condition") -> object:
    """Poll ``check()`` every 20 ms until it returns something truthy; AssertionError naming ``what`` after
    ``timeout`` seconds."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        got = check()
        if got:
            return got
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


class Cluster:
    """`dask scheduler` on a fixed loopback port and ``workers`` `dask worker` processes (1 thread each, with a
    nanny, which starts a new worker process when its worker dies). ``env`` goes to every process (the workers'
    teacher reads it). ``start()`` returns once every worker has joined; ``stop()`` SIGKILLs whatever is left."""

    def __init__(self, port: int, folder: Path, workers: int = 2, **env: str) -> None:
        self.address = f"tcp://127.0.0.1:{port}"
        self.folder, self.port, self.n, self.env = Path(folder), port, workers, env
        self.procs: list[subprocess.Popen] = []
        self.scheduler: subprocess.Popen | None = None

    def _dask(self, *args: str) -> subprocess.Popen:
        exe = str(Path(sys.executable).parent / "dask")
        log = open(self.folder / f"{args[0]}-{len(self.procs)}.log", "w")  # noqa: SIM115  (closed with the process)
        # a session of its own: a SIGKILL of the group ends a nanny and its worker process together
        p = subprocess.Popen([exe, *args], cwd=REPO, env=_env(**self.env), stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)
        log.close()
        self.procs.append(p)
        return p

    def start(self) -> Cluster:
        """Start the scheduler and the workers; on any failure, end what was started and raise."""
        self.folder.mkdir(parents=True, exist_ok=True)
        try:
            info = self.folder / f"scheduler-{len(self.procs)}.json"
            self.scheduler = self._dask("scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                                        "--no-dashboard", "--scheduler-file", str(info))
            wait_until(info.exists, what=f"the scheduler at {self.address}")
            for _ in range(self.n):
                self._dask("worker", self.address, "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1")
            from distributed import Client

            with Client(self.address, timeout="30s") as c:
                c.wait_for_workers(self.n, timeout=WAIT_S)
        except BaseException:
            self.stop()
            raise
        return self

    def kill_scheduler(self) -> None:
        """SIGKILL the scheduler process (no goodbye to its workers or clients)."""
        assert self.scheduler is not None
        self.scheduler.send_signal(signal.SIGKILL)
        self.scheduler.wait(timeout=30)

    def stop(self) -> None:
        for p in self.procs:  # the whole group: a nanny that has exited may leave its worker process behind
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait(timeout=30)
