"""Folder listings and file checks: headers only by default (no decoding: a 10,000-file tree lists in about a
second), or the image data too (``Checker(data=True)``, what `distill splits` runs)."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from distill.labels.errors import DataError
from distill.labels.kitti_png import png_data_problem, png_info

NAME = re.compile(r"^(\d{6})_(\d{2})\.png$")
SEQ_PREFIX = re.compile(r"^(\d{6})(?:_(\d{2}))?")
# What each kind of file must be, from its IHDR: bit depth and colour types (docs/discovery.md).
EXPECT = {
    "image": (8, ("RGB", "RGBA", "palette")),
    "disp": (16, ("gray",)),
    "flow": (16, ("RGB",)),
    "obj_map": (8, ("gray",)),
}
DESCRIBE = {"image": "an 8-bit colour PNG", "disp": "a 16-bit gray PNG", "flow": "a 16-bit RGB PNG",
            "obj_map": "an 8-bit gray PNG"}


def kind_of(folder: str) -> str:
    """The file kind held by an image or GT folder name."""
    if folder.startswith("image_"):
        return "image"
    if folder.startswith("disp_"):
        return "disp"
    if folder.startswith("flow_"):
        return "flow"
    return "obj_map"


@dataclass
class FolderScan:
    """One folder's ``NNNNNN_FF.png`` files by (seq, frame), and every name that does not belong.

    ``strays``: names tied to no sample (wrong pattern, unexpected frame, subfolders), relative to the
    root; ``seq_strays``: seq -> [(frame or None, name)] for odd names that start with a sequence id
    (``000002_10.jpg``), which are reported on that sequence's samples.
    """

    path: Path
    exists: bool
    files: dict[tuple[int, int], Path] = field(default_factory=dict)
    strays: list[str] = field(default_factory=list)
    seq_strays: dict[int, list[tuple[int | None, str]]] = field(default_factory=dict)

    def seqs(self) -> set[int]:
        return {seq for seq, _ in self.files}


def scan_folder(path: Path, allowed_frames: frozenset[int], rel: Path) -> FolderScan:
    """List ``path`` once. Dot-files (editors', our own temp files) are ignored."""
    scan = FolderScan(path, path.is_dir())
    if not scan.exists:
        return scan
    with os.scandir(path) as it:
        entries = sorted(it, key=lambda e: e.name)
    for e in entries:
        name = e.name
        if name.startswith("."):
            continue
        shown = f"{rel / name}{'/' if e.is_dir() else ''}"
        m = NAME.match(name)
        if m and not e.is_dir():
            seq, frame = int(m.group(1)), int(m.group(2))
            if frame in allowed_frames:
                scan.files[(seq, frame)] = Path(e.path)
            else:
                scan.strays.append(f"{shown}: stray name (frame {frame:02d} is not expected here)")
            continue
        p = SEQ_PREFIX.match(name)
        if p:
            frame = int(p.group(2)) if p.group(2) else None
            scan.seq_strays.setdefault(int(p.group(1)), []).append((frame, shown))
        else:
            scan.strays.append(f"{shown}: stray name (expected NNNNNN_FF.png)")
    return scan


class Checker:
    """Header checks with a cache: a multiview frame is shared by two pairs but read once. A file whose real path
    (symlinks followed) lies outside the root is a problem, as the readers of a label set refuse such paths
    (distill.labels.within). ``data``: also check
    each PNG's image data (chunk CRCs and the inflated size, distill.labels.kitti_png.png_data_problem; one
    read and inflate per file instead of 38 bytes)."""

    def __init__(self, root: Path, data: bool = False) -> None:
        self.root = root
        self.real_root = Path(os.path.realpath(root))  # a file whose real path lies elsewhere is refused
        self.data = data
        self._data: dict[Path, str | None] = {}  # path -> png_data_problem, filled by prefetch_data
        self._cache: dict[tuple[Path, str], tuple[tuple[int, int] | None, str | None]] = {}

    def prefetch_data(self, paths: list[Path]) -> None:
        """Check the image data of ``paths`` on a thread per core (the reads and zlib's inflate release the GIL;
        a real KITTI tree is ~15 GB of PNGs), so that :meth:`check` finds each answer ready."""
        from concurrent.futures import ThreadPoolExecutor

        todo = [p for p in paths if p not in self._data]
        with ThreadPoolExecutor(max_workers=max(1, min(16, os.cpu_count() or 1))) as pool:
            self._data.update(zip(todo, pool.map(png_data_problem, todo), strict=True))

    def rel(self, path: Path) -> str:
        try:
            return str(path.relative_to(self.root))
        except ValueError:
            return str(path)

    def check(self, path: Path, kind: str) -> tuple[tuple[int, int] | None, str | None]:
        """(size (W, H) or None, problem or None) for an existing file expected to be of ``kind``."""
        key = (path, kind)
        if key not in self._cache:
            self._cache[key] = self._check(path, kind)
        return self._cache[key]

    def outside(self, path: Path) -> str | None:
        """Why ``path`` is refused when its real path (symlinks followed) lies outside the root, else None."""
        real = Path(os.path.realpath(path))
        if real == self.real_root or self.real_root in real.parents:
            return None
        return f"a symlink that leads outside the KITTI root (to {real})"

    def _check(self, path: Path, kind: str) -> tuple[tuple[int, int] | None, str | None]:
        if (outside := self.outside(path)) is not None:  # what a label set's reader refuses (distill.labels.within)
            return None, f"{self.rel(path)}: {outside}"
        try:
            w, h, depth, colour = png_info(path)
        except DataError as e:
            return None, f"{self.rel(path)}: {e.problem}"
        want_depth, want_colour = EXPECT[kind]
        if depth != want_depth or colour not in want_colour:
            return None, f"{self.rel(path)}: expected {DESCRIBE[kind]}, found a {depth}-bit {colour} PNG"
        if w == 0 or h == 0:
            return None, f"{self.rel(path)}: PNG header gives an empty size {w}×{h}"
        problem = (self._data[path] if path in self._data else png_data_problem(path)) if self.data else None
        if problem is not None:
            return None, f"{self.rel(path)}: {problem}"
        return (w, h), None
