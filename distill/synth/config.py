"""SynthConfig: what `distill synth` renders, and the two presets (CLI default, demo)."""

from __future__ import annotations

from dataclasses import dataclass

from distill.checks import check_fields, ranged
from distill.errors import ConfigError

KITTI_SIZE = (1242, 375)  # (W, H) of the 2011_09_26 recordings
# peak memory of rendering one frame per pixel of the image (measured: ~360 B/px at 320x96 … 1920x576, the same
# for 12 or 24 frames), with a margin
RENDER_BYTES_PER_PX = 400


@dataclass(frozen=True)
class SynthConfig:
    """A synthetic KITTI tree.

    sequences: number of sequences (ids 000000 … N−1); width, height: image size in px (the rig's
    focal length and principal point scale with it); seed: everything is a function of (seed, seq);
    frames: multiview frames per sequence (KITTI: 21, 00 … 20; the GT pair 10→11 needs ≥ 12);
    noise_sigma: sensor noise std in 8-bit DN; illumination: amplitude of the per-frame/per-view gain
    change (0 gives photometrically constant frames; tests use 0/0 to check the GT by warping);
    lidar_top: fraction of rows at the top without GT in data_scene_flow (KITTI: rows < ~100 of 375);
    lidar_range: metres beyond which data_scene_flow has no GT (a LiDAR's reach).
    Each number's range is its field's (distill.checks.ranged); `distill synth` names its options instead.
    """

    sequences: int = ranged(4, 1, 999_999)
    width: int = ranged(KITTI_SIZE[0], 64, 8192)
    height: int = ranged(KITTI_SIZE[1], 32, 4096)
    seed: int = ranged(0, 0, 2**32 - 1)
    frames: int = ranged(21, 12, 99)
    noise_sigma: float = ranged(2.0, 0, 64)  # beyond 64 DN the 8-bit images are saturated noise
    illumination: float = ranged(0.06, 0, 0.5)
    lidar_top: float = ranged(0.27, 0, 1, open_high=True)
    lidar_range: float = ranged(80.0, 0, 10_000, open_low=True)

    def __post_init__(self) -> None:
        check_fields(self)
        check_render_memory(self.width, self.height)


def check_render_memory(width: int, height: int) -> None:
    """ConfigError when rendering a ``width``×``height`` frame would not fit in this machine's memory."""
    from distill.machine import memory_bytes

    need, have = width * height * RENDER_BYTES_PER_PX, memory_bytes()
    if have is not None and need > have:
        raise ConfigError(f"--width × --height {width}x{height}: rendering needs about {need / 2**30:.3g} GiB, more "
                          f"than this machine's memory ({have / 2**30:.3g} GiB)")


# `distill synth OUT` with no options: 4 full-size KITTI-like sequences.
DEFAULT = SynthConfig()
# The demo's dataset (`distill synth OUT --preset demo`): small enough for a CPU end-to-end run.
PRESETS = {
    "kitti": DEFAULT,
    "demo": SynthConfig(sequences=4, width=320, height=128),
    "test": SynthConfig(sequences=3, width=320, height=96),
}
