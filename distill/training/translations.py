"""Pure translations of real images: a training source on which only matching gives the answer.

Each sample is one image seen four times: R1 is L1 moved by a disparity d, L2 by a flow (u, v), R2 by both, each
constant over the image. On a driving scene, depth and a typical flow are predictable from L1 alone, and a
student trained there from scratch learns exactly that and leaves its correlations unused (distill/student/views.py).
Here L1 says nothing about d, u or v, so a few hundred steps teach the correlations to carry the answer;
pre-training then keeps using them (docs/student.md, "Does the student match?"). This is the part of
FlyingThings3D, where objects fly at random, that a synthetic driving tree lacks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from distill.labels.kitti_png import read_image
from distill.labels.schema import Labels


@dataclass(frozen=True)
class Moves:
    """Ranges in px of the constant moves: d ~ U[disparity], u ~ U[±flow_x], v ~ U[±flow_y]."""

    disparity: tuple[float, float] = (0.0, 8.0)
    flow_x: float = 6.0
    flow_y: float = 4.0


def moved(image: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """H×W×3 uint8: out(x, y) = image(x + dx, y + dy), bilinear, edges replicated."""
    h, w = image.shape[:2]
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32) + np.float32(dx),
                         np.arange(h, dtype=np.float32) + np.float32(dy))
    return cv2.remap(image, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


class TranslationSource:
    """Samples for distill.training.data.TrainDataset: ``load(i)`` moves image i by draws that depend on (seed, i) only.

    A point at x in L1 is at x − d in R1 and at x + (u, v) in L2, so R1 samples the image at x + d, L2 at
    x − (u, v) and R2 at x + d − (u, v). Labels: d1 = d2 = d, flow = (u, v), valid everywhere.
    """

    def __init__(self, images: Sequence[Path], seed: int = 0, moves: Moves = Moves()) -> None:
        self.images, self.seed, self.moves = list(images), int(seed), moves

    def __len__(self) -> int:
        return len(self.images)

    def name(self, i: int) -> str:
        return f"translation/{Path(self.images[i]).stem}"

    def draw(self, i: int) -> tuple[float, float, float]:
        """(d, u, v) of sample i in px."""
        rng = np.random.default_rng([self.seed, int(i)])
        m = self.moves
        return (float(rng.uniform(*m.disparity)), float(rng.uniform(-m.flow_x, m.flow_x)),
                float(rng.uniform(-m.flow_y, m.flow_y)))

    def load(self, i: int) -> tuple[dict[str, np.ndarray], Labels]:
        image = read_image(self.images[i])
        d, u, v = self.draw(i)
        imgs = {"l1": image, "r1": moved(image, d, 0.0), "l2": moved(image, -u, -v), "r2": moved(image, d - u, -v)}
        h, w = image.shape[:2]
        disp = np.full((h, w), d, np.float32)
        flow = np.dstack([np.full((h, w), u, np.float32), np.full((h, w), v, np.float32)])
        ones = np.ones((h, w), bool)
        return imgs, Labels(d1=disp, d2=disp.copy(), flow=flow, valid={"d1": ones, "d2": ones, "flow": ones})
