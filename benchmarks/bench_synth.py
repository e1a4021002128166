"""Seconds per full-size (1242×375) 21-frame synthetic sequence: rendering + dense GT in memory, and the
whole `distill synth` path (PNG encoding and writing on a thread pool included).

Prints JSON with machine(): for each part the wall time, the process CPU time (time.process_time: all
threads, OpenCV's included), and for the write the CPU time of the main thread and of each encoder
thread, plus the load average before and after, so that figures taken on a shared, loaded machine can
be judged (CPU time ≈ what an idle machine's wall time would be on one core). Render + GT is timed with the GT
of pair t on a helper thread while frame t+2 renders (the default; its CPU = process − main) and
serially (render_serial_runs).

    python benchmarks/bench_synth.py [--repeats 2] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from distill.machine import machine  # noqa: E402
from distill.synth import Sequence, SynthConfig  # noqa: E402
from distill.synth.writer import write_sequence  # noqa: E402


class TimedPool(ThreadPoolExecutor):
    """A ThreadPoolExecutor that adds up each worker thread's CPU time (time.thread_time) over its jobs."""

    def __init__(self, workers: int) -> None:
        super().__init__(workers)
        self.cpu: dict[str, float] = {}
        self._lock = threading.Lock()

    def submit(self, fn, /, *args, **kwargs):
        def timed():
            t0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                name = threading.current_thread().name
                with self._lock:
                    self.cpu[name] = self.cpu.get(name, 0.0) + time.thread_time() - t0

        return super().submit(timed)


def _clock():
    return time.perf_counter(), time.process_time(), time.thread_time()


def _since(start) -> dict:
    w, p, t = _clock()
    return {"wall_s": round(w - start[0], 3), "process_cpu_s": round(p - start[1], 3),
            "main_thread_cpu_s": round(t - start[2], 3)}


def main(repeats: int = 2, threads: int = 2) -> dict:
    cfg = SynthConfig(sequences=1)
    load_before = os.getloadavg()
    render, serial, write = [], [], []
    for r in range(repeats):
        for overlap, runs in ((True, render), (False, serial)):
            start = _clock()
            for _ in Sequence.build(cfg, r).frames(overlap=overlap):
                pass
            runs.append(_since(start))
        with tempfile.TemporaryDirectory() as tmp, TimedPool(threads) as pool:
            start = _clock()
            write_sequence(Path(tmp), cfg, r, pool)
            rec = _since(start)
            rec["encoder_thread_cpu_s"] = {k: round(v, 3) for k, v in sorted(pool.cpu.items())}
            rec["bytes"] = sum(p.stat().st_size for p in Path(tmp).rglob("*.png"))
            write.append(rec)
    best_r = min(render, key=lambda x: x["wall_s"])
    best_w = min(write, key=lambda x: x["wall_s"])
    return {"benchmark": "synth", "size": [cfg.width, cfg.height], "frames": cfg.frames, "threads": threads,
            "render_and_gt_s_per_sequence": best_r["wall_s"], "render_and_gt_cpu_s": best_r["process_cpu_s"],
            "with_png_writing_s_per_sequence": best_w["wall_s"], "with_png_writing_cpu_s": best_w["process_cpu_s"],
            "render_runs": render, "render_serial_runs": serial, "write_runs": write,
            "loadavg_before": [round(x, 2) for x in load_before],
            "loadavg_after": [round(x, 2) for x in os.getloadavg()], "machine": machine()}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    print(json.dumps(main(a.repeats, a.threads), indent=2))
