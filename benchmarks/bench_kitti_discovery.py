"""Time `discover()` on a full-size KITTI tree: data_scene_flow (200 + 200 sequences, 6 GT folders) and
data_scene_flow_multiview (200 + 200 sequences × 21 frames × 2 cameras), about 19,600 PNGs.

The PNGs are header-correct stand-ins (signature, IHDR of a real KITTI size and type, IEND): discovery reads
only headers and tails, so timing them is timing the real thing without 15 GB of pixels. Prints JSON with
machine().

    .venv/bin/python benchmarks/bench_kitti_discovery.py [--sequences 200] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import zlib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from distill.kitti import discover  # noqa: E402
from distill.machine import machine  # noqa: E402

SIZES = [(1242, 375), (1224, 370), (1238, 374), (1226, 370), (1241, 376)]  # the five KITTI sizes
GT = {"disp_occ_0": (16, 0), "disp_noc_0": (16, 0), "disp_occ_1": (16, 0), "disp_noc_1": (16, 0),
      "flow_occ": (16, 2), "flow_noc": (16, 2)}


def _chunk(kind: bytes, data: bytes) -> bytes:
    return len(data).to_bytes(4, "big") + kind + data + zlib.crc32(kind + data).to_bytes(4, "big")


def fake_png(w: int, h: int, depth: int, colour: int) -> bytes:
    ihdr = w.to_bytes(4, "big") + h.to_bytes(4, "big") + bytes([depth, colour, 0, 0, 0])
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(b"")) + _chunk(b"IEND", b"")


def build(root: Path, n: int) -> int:
    files = 0
    for part in ("training", "testing"):
        for zipdir, frames in (("data_scene_flow", (10, 11)), ("data_scene_flow_multiview", range(21))):
            d = root / zipdir / part
            for sub in ("image_2", "image_3", *(GT if part == "training" and zipdir == "data_scene_flow" else ())):
                (d / sub).mkdir(parents=True)
            for seq in range(n):
                w, h = SIZES[seq % len(SIZES)]
                img = fake_png(w, h, 8, 2)
                for f in frames:
                    for cam in ("image_2", "image_3"):
                        (d / cam / f"{seq:06d}_{f:02d}.png").write_bytes(img)
                        files += 1
                if part == "training" and zipdir == "data_scene_flow":
                    for g, (depth, colour) in GT.items():
                        (d / g / f"{seq:06d}_10.png").write_bytes(fake_png(w, h, depth, colour))
                        files += 1
    return files


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        files = build(root, args.sequences)
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            d = discover(root)
            times.append(time.perf_counter() - t0)
        counts = {k: len(v) for k, v in d.splits.items()}
        assert not d.problems, d.problems[:5]
    print(json.dumps({"bench": "kitti_discovery", "files": files, "samples": counts,
                      "seconds": [round(t, 3) for t in times], "best_s": round(min(times), 3),
                      "note": "page cache warm (files just written); 2-core machine shared with other jobs",
                      "machine": machine()}, indent=2))


if __name__ == "__main__":
    main()
