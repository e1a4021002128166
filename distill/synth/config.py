"""SynthConfig: what `distill synth` renders, and the two presets (CLI default, demo)."""

from __future__ import annotations

from dataclasses import dataclass

from distill.errors import ConfigError

KITTI_SIZE = (1242, 375)  # (W, H) of the 2011_09_26 recordings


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
    """

    sequences: int = 4
    width: int = KITTI_SIZE[0]
    height: int = KITTI_SIZE[1]
    seed: int = 0
    frames: int = 21
    noise_sigma: float = 2.0
    illumination: float = 0.06
    lidar_top: float = 0.27
    lidar_range: float = 80.0

    def __post_init__(self) -> None:
        if self.sequences < 1 or self.sequences > 1_000_000:
            raise ConfigError(f"sequences (--num-sequences) must be in 1..999999, got {self.sequences}")
        if self.width < 64 or self.height < 32 or self.width > 8192 or self.height > 4096:
            raise ConfigError(f"image size {self.width}x{self.height} is outside 64x32 .. 8192x4096")
        if self.frames < 12 or self.frames > 99:
            raise ConfigError(f"--frames must be in 12..99 (the GT pair is 10->11), got {self.frames}")
        if self.noise_sigma < 0 or self.illumination < 0 or self.illumination > 0.5:
            raise ConfigError("noise_sigma must be >= 0 and illumination in [0, 0.5]")
        if not 0.0 <= self.lidar_top < 1.0 or self.lidar_range <= 0:
            raise ConfigError("lidar_top must be in [0, 1) and lidar_range > 0")


# `distill synth OUT` with no options: 4 full-size KITTI-like sequences.
DEFAULT = SynthConfig()
# The demo's dataset (`distill synth OUT --preset demo`): small enough for a CPU end-to-end run.
PRESETS = {
    "kitti": DEFAULT,
    "demo": SynthConfig(sequences=4, width=320, height=128),
    "test": SynthConfig(sequences=3, width=320, height=96),
}
