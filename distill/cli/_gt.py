"""The KITTI GT folder that `eval` and `show` read: --gt itself, or the training split of the tree --root."""

from __future__ import annotations

from pathlib import Path


def gt_folder(root: Path | None, gt: Path | None) -> Path:
    """The GT folder: --gt itself, or the training split of the KITTI tree --root."""
    import distill.checks as _checks
    from distill.errors import ConfigError, DataError

    if (root is None) == (gt is None):
        raise ConfigError("give --root KITTI (its training split is the GT) or --gt GT_FOLDER, one of them")
    if gt is not None:
        return _checks.in_dir(gt, "--gt")
    from distill.kitti.layout import locate

    root = _checks.in_dir(root, "--root")  # its own message names --root
    try:
        _, sources, _ = locate(root)
    except DataError as e:  # the same class (a missing tree: 1, a folder that is no tree: 2), naming --root
        raise type(e)(e.path, f"{e.problem} (--root)") from None
    found = next((s.dir for s in sources if s.split == "training"), None)
    if found is None:
        raise DataError(root, "holds no training split with GT (--root)")
    return found
