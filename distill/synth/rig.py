"""The calibrated stereo rig and the ego-motion of the car that carries it.

Frames: world x right, y down, z forward (the camera convention), the road is the plane y = +height.
A camera pose is (R_cw, C): a world point P maps to camera coordinates R_cw (P − C). The right camera
sits `baseline` metres to the right of the left one, so x_R = x_L − fx·B/Z (disparity positive).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from distill.labels.calib import Calib

# KITTI 2011_09_26 P_rect_02 at 1242×375 (calib_cam_to_cam of that day gives a 0.5327 m
# baseline); 0.54 m, as most codebases use.
KITTI_FX, KITTI_FY, KITTI_CX, KITTI_CY = 721.5377, 721.5377, 609.5593, 172.8540
BASELINE_M = 0.54
CAMERA_HEIGHT_M = 1.65


@dataclass(frozen=True)
class Rig:
    """Pinhole stereo rig: intrinsics in px, baseline in m, image size (W, H)."""

    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    width: int
    height: int

    @classmethod
    def kitti_like(cls, width: int, height: int) -> Rig:
        """KITTI's rig scaled to width×height (fx with the width, fy with the height)."""
        sx, sy = width / 1242.0, height / 375.0
        return cls(KITTI_FX * sx, KITTI_FY * sy, KITTI_CX * sx, KITTI_CY * sy, BASELINE_M, width, height)

    def calib(self) -> Calib:
        return Calib(self.fx, self.fy, self.cx, self.cy, self.baseline, (self.width, self.height))

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Normalised ray coordinates of the pixel centres: X (W,) = (x − cx)/fx, Y (H,) = (y − cy)/fy."""
        x = (np.arange(self.width, dtype=np.float64) - self.cx) / self.fx
        y = (np.arange(self.height, dtype=np.float64) - self.cy) / self.fy
        return x.astype(np.float32), y.astype(np.float32)


def yaw_matrix(yaw: float) -> np.ndarray:
    """Rotation about the (down-pointing) y axis: local → world for a heading ``yaw`` (rad, + turns right)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True)
class EgoMotion:
    """The car drives forward at ``speed`` m/frame, turning at ``yaw_rate`` rad/frame, pitching slightly."""

    speed: float
    yaw_rate: float
    pitch_amp: float
    pitch_phase: float

    def pose(self, t: int, view: int = 0, baseline: float = BASELINE_M) -> tuple[np.ndarray, np.ndarray]:
        """(R_cw 3×3, C 3) of the left (view 0) or right (view 1) camera at frame t."""
        yaw, pos = 0.0, np.zeros(3)
        for _ in range(t):  # integrate heading then position (t ≤ 99: a loop is fine)
            pos = pos + yaw_matrix(yaw + 0.5 * self.yaw_rate) @ np.array([0.0, 0.0, self.speed])
            yaw += self.yaw_rate
        pitch = self.pitch_amp * np.sin(self.pitch_phase + 0.9 * t)
        cp, sp = np.cos(pitch), np.sin(pitch)
        r_pitch = np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
        r_wc = yaw_matrix(yaw) @ r_pitch  # camera → world
        centre = pos + r_wc @ np.array([baseline * view, 0.0, 0.0])
        return r_wc.T, centre
