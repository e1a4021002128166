"""FlyingThings3D pre-training data: the DispNet/FlowNet2 "subset" layout, as the official DWARF
code reads it (docs/training.md, schedule ft3d).

    ROOT/{train,val}/image_clean/{left,right}/%07d.png
    ROOT/{train,val}/disparity/left/%07d.pfm
    ROOT/{train,val}/disparity_change/left/into_future/%07d.pfm
    ROOT/{train,val}/flow/left/into_future/%07d.flo

A pair t → t+1 exists where frame t has its disparity, change and flow and t+1 has both images
(the last frame of every 10-frame sequence has no forward flow). The subset stores *negative*
left disparities; the loader converts to our positive-px convention (sign read from the data).
D2 = disparity + disparity_change (absolute t+1 disparity on the L1 grid), as the official loader.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distill.labels.errors import DataError
from distill.labels.flo import read_flo
from distill.labels.kitti_png import read_image
from distill.labels.pfm import read_pfm
from distill.labels.schema import Labels
from distill.labels.shard import IMAGE_KEYS


def _paths(root: Path, t: int) -> dict[str, Path]:
    f = f"{t:07d}"
    return {"l1": root / "image_clean" / "left" / f"{f}.png", "r1": root / "image_clean" / "right" / f"{f}.png",
            "l2": root / "image_clean" / "left" / f"{t + 1:07d}.png",
            "r2": root / "image_clean" / "right" / f"{t + 1:07d}.png",
            "disp": root / "disparity" / "left" / f"{f}.pfm",
            "change": root / "disparity_change" / "left" / "into_future" / f"{f}.pfm",
            "flow": root / "flow" / "left" / "into_future" / f"{f}.flo"}


class FT3DSource:
    """Pairs of one split of a FlyingThings3D-subset tree; a source for ``distill.training.data.TrainDataset``."""

    def __init__(self, root: str | Path, split: str = "train") -> None:
        self.root = Path(root) / split
        left = self.root / "image_clean" / "left"
        if not left.is_dir():
            raise DataError(left, "not a FlyingThings3D subset tree (no image_clean/left)")
        frames = sorted(int(p.stem) for p in left.glob("*.png") if p.stem.isdigit())
        self.frames = [t for t in frames if all(p.is_file() for p in _paths(self.root, t).values())]
        if not self.frames:
            raise DataError(self.root, "no complete pair (images t, t+1, disparity, disparity_change, flow)")

    def __len__(self) -> int:
        return len(self.frames)

    def name(self, i: int) -> str:
        return f"ft3d/{self.root.name}/{self.frames[i]:07d}"

    def load(self, i: int) -> tuple[dict[str, np.ndarray], Labels]:
        p = _paths(self.root, self.frames[i])
        imgs = {k: read_image(p[k]) for k in IMAGE_KEYS}
        disp, change = read_pfm(p["disp"]), read_pfm(p["change"])
        flow = read_flo(p["flow"])
        if disp.shape != imgs["l1"].shape[:2] or change.shape != disp.shape or flow.shape[:2] != disp.shape:
            raise DataError(p["disp"], f"label sizes {disp.shape}/{change.shape}/{flow.shape[:2]} differ from "
                                       f"the image {imgs['l1'].shape[:2]}")
        sign = np.float32(-1.0 if np.nanmedian(disp) < 0 else 1.0)  # the subset is negative, full FT3D positive
        d1 = sign * disp
        d2 = sign * (disp + change)
        ok = np.isfinite(d1) & np.isfinite(d2) & np.isfinite(flow).all(-1)
        # the official FT3D loss has no mask (NaN → 0); keep every finite pixel valid
        return imgs, Labels(d1=np.nan_to_num(d1), d2=np.nan_to_num(d2), flow=np.nan_to_num(flow).astype(np.float32),
                            valid={"d1": ok, "d2": ok, "flow": ok})
