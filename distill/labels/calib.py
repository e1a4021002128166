"""KITTI ``calib_cam_to_cam`` files: the rectified intrinsics of camera 2 and the stereo baseline.

Use P_rect_02, not K_02 (K_02 is the unrectified matrix; a known pitfall of KITTI readers).
Baseline = (P_rect_02[0,3] − P_rect_03[0,3]) / fx, 0.5327 m on 2011_09_26.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from distill.labels.errors import DataError


@dataclass(frozen=True)
class Calib:
    """Rectified stereo calibration of the left colour camera (image_2).

    fx, fy, cx, cy in pixels; baseline in metres; size (width, height) of S_rect_02 when present.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    size: tuple[int, int] | None = None

    def depth(self, disp: np.ndarray) -> np.ndarray:
        """Depth in metres from disparity in pixels (f·B/d); inf where d ≤ 0."""
        with np.errstate(divide="ignore"):
            return np.where(disp > 0, self.fx * self.baseline / np.maximum(disp, 1e-12), np.inf)


def parse_calib_text(text: str, path: str | Path = "<calib>") -> dict[str, np.ndarray]:
    """``key: v1 v2 ...`` lines → float arrays (non-numeric values such as calib_time are skipped)."""
    out: dict[str, np.ndarray] = {}
    for line in text.splitlines():
        if ":" not in line:
            continue
        key, _, val = line.partition(":")
        try:
            out[key.strip()] = np.array([float(x) for x in val.split()], dtype=np.float64)
        except ValueError:
            continue
    if not out:
        raise DataError(path, "no 'key: numbers' lines found; not a KITTI calibration file")
    return out


def read_calib_cam_to_cam(path: str | Path) -> Calib:
    """Read ``calib_cam_to_cam/<seq>.txt`` → Calib from P_rect_02 and P_rect_03."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "file is missing")
    try:
        text = path.read_text(errors="replace")
    except OSError as e:
        raise DataError(path, f"cannot read ({e.strerror})") from e
    fields = parse_calib_text(text, path)
    for key in ("P_rect_02", "P_rect_03"):
        if key not in fields or fields[key].size != 12:
            raise DataError(path, f"{key} is missing or does not have 12 numbers")
        if not np.isfinite(fields[key]).all():
            raise DataError(path, f"{key} holds a NaN or infinite number")
    p2 = fields["P_rect_02"].reshape(3, 4)
    p3 = fields["P_rect_03"].reshape(3, 4)
    fx, fy = p2[0, 0], p2[1, 1]
    if fx <= 0 or fy <= 0:
        raise DataError(path, f"P_rect_02 focal lengths ({fx}, {fy}) are not positive")
    baseline = float((p2[0, 3] - p3[0, 3]) / fx)
    if not baseline > 0:  # camera 3 sits right of camera 2 (P_rect_03[0,3] = -fx·B): else a damaged or swapped rig
        raise DataError(path, f"stereo baseline {baseline} m (from P_rect_02/03) is not positive")
    return Calib(fx=float(fx), fy=float(fy), cx=float(p2[0, 2]), cy=float(p2[1, 2]), baseline=baseline,
                 size=_rect_size(fields, path))


def _rect_size(fields: dict[str, np.ndarray], path: Path) -> tuple[int, int] | None:
    """(width, height) of S_rect_02 when present; DataError unless they are positive whole pixel counts."""
    s = fields.get("S_rect_02")
    if s is None or s.size != 2:
        return None
    if not (np.isfinite(s).all() and (s >= 1).all() and (s <= 1e6).all()):
        raise DataError(path, f"S_rect_02 {s.tolist()} is not an image size")
    return int(round(s[0])), int(round(s[1]))


def format_calib_cam_to_cam(calib: Calib) -> str:
    """A ``calib_cam_to_cam`` text with rectified cameras 02/03 for ``calib`` (used by the synthetic set).

    Cameras 00/01 are written as the same rectified rig, so readers that look for any P_rect_0x work.
    """
    w, h = calib.size if calib.size else (0, 0)
    lines = ["calib_time: 01-Jan-2000 00:00:00", "corner_dist: 9.950000e-02"]
    for cam, tx in (("00", 0.0), ("01", -calib.baseline), ("02", 0.0), ("03", -calib.baseline)):
        p = np.array(
            [[calib.fx, 0, calib.cx, calib.fx * tx], [0, calib.fy, calib.cy, 0], [0, 0, 1, 0]], dtype=np.float64
        )
        k = p[:, :3]
        lines += [
            f"S_{cam}: {w:.6e} {h:.6e}",
            f"K_{cam}: " + " ".join(f"{x:.6e}" for x in k.ravel()),
            f"D_{cam}: " + " ".join(f"{0.0:.6e}" for _ in range(5)),
            f"R_{cam}: " + " ".join(f"{x:.6e}" for x in np.eye(3).ravel()),
            f"T_{cam}: " + " ".join(f"{x:.6e}" for x in (tx, 0.0, 0.0)),
            f"S_rect_{cam}: {w:.6e} {h:.6e}",
            f"R_rect_{cam}: " + " ".join(f"{x:.6e}" for x in np.eye(3).ravel()),
            f"P_rect_{cam}: " + " ".join(f"{x:.6e}" for x in p.ravel()),
        ]
    return "\n".join(lines) + "\n"
