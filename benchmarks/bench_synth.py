"""Seconds per full-size (1242×375) 21-frame synthetic sequence: rendering + dense GT in memory, and the
whole `distill synth` path (PNG encoding and writing included). Prints JSON with machine()."""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._machine import machine  # noqa: E402
from distill.synth import Sequence, SynthConfig  # noqa: E402
from distill.synth.writer import write_sequence  # noqa: E402


def main(repeats: int = 2) -> dict:
    cfg = SynthConfig(sequences=1)
    render, total = [], []
    for r in range(repeats):
        t0 = time.perf_counter()
        for _ in Sequence.build(cfg, r).frames():
            pass
        render.append(time.perf_counter() - t0)
        from concurrent.futures import ThreadPoolExecutor

        with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(2) as pool:
            t0 = time.perf_counter()
            write_sequence(Path(tmp), cfg, r, pool)
            total.append(time.perf_counter() - t0)
    return {"benchmark": "synth", "size": [cfg.width, cfg.height], "frames": cfg.frames,
            "render_and_gt_s_per_sequence": round(min(render), 3), "with_png_writing_s_per_sequence":
            round(min(total), 3), "all_render_s": [round(x, 3) for x in render],
            "all_total_s": [round(x, 3) for x in total], "machine": machine()}


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
