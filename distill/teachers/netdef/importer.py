"""TF checkpoint → safetensors for the netdef stacks; loading those files into the PyTorch modules.

``import_checkpoint(teacher, prefix, out)`` selects the stack's variables by exact name (names.py), refuses
on missing, mis-shaped, non-float32 or non-finite ones, reports every extra key (global_step, Adam slots,
other nets) and ignores it, converts the layouts and writes the safetensors atomically.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from distill.labels.atomic import atomic_path
from distill.labels.errors import ConfigError, DataError
from distill.labels.shard import sha256_file
from distill.teachers.netdef import names
from distill.teachers.netdef.stacks import STACKS
from distill.teachers.tfbundle import BundleReader

FORMAT = "distill-netdef-torch/1"


@dataclass(frozen=True)
class ImportReport:
    teacher: str
    out: Path
    tensors: int
    parameters: int
    sha256: str
    extras: tuple[str, ...] = field(default=())  # checkpoint keys that were ignored


def build_stack(teacher: str, device: str | torch.device = "cpu") -> torch.nn.Module:
    """An un-initialised-cost stack for ``teacher`` (``device="meta"`` allocates nothing)."""
    if teacher not in names.NETS:
        raise ConfigError(f"no netdef stack for {teacher!r}; importable: {', '.join(sorted(names.NETS))}")
    with torch.device(device):
        return STACKS[names.NETS[teacher][0]]()


def expected(teacher: str) -> dict[str, tuple[int, ...]]:
    """TF name → TF shape of every variable the stack needs."""
    return names.expected_variables(build_stack(teacher, "meta"))


def import_checkpoint(teacher: str, prefix: str | Path, out: str | Path) -> ImportReport:
    """Convert the TF checkpoint at ``prefix`` into a safetensors file of the stack's PyTorch parameters."""
    from safetensors.numpy import save_file

    want = expected(teacher)
    reader = BundleReader(prefix)
    have = reader.entries
    missing = [n for n in want if n not in have]
    if missing:
        shown = ", ".join(missing[:8]) + (f", … ({len(missing)} in all)" if len(missing) > 8 else "")
        raise DataError(reader.index_path, f"not a {teacher} checkpoint: {len(missing)} of {len(want)} "
                        f"variables missing: {shown}")
    bad = [f"{n} is {have[n].dtype}{list(have[n].shape)}, expected float32{list(s)}"
           for n, s in want.items() if have[n].shape != s or have[n].dtype != "float32"]
    if bad:
        raise DataError(reader.index_path, f"{len(bad)} mis-shaped variable(s) for {teacher}: " + "; ".join(bad[:8]))
    tensors: dict[str, np.ndarray] = {}
    for n in want:
        value = reader.get(n)
        if not np.isfinite(value).all():
            raise DataError(reader.index_path, f"{n} holds non-finite values")
        tensors[names.torch_name(n)] = names.to_torch(n, value)
    extras = tuple(sorted(set(have) - set(want)))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        save_file(tensors, str(tmp), metadata={"format": FORMAT, "teacher": teacher, "source": str(reader.prefix)})
    return ImportReport(teacher, out, len(tensors), sum(int(v.size) for v in tensors.values()), sha256_file(out),
                        extras)


def load_weights(model: torch.nn.Module, path: str | Path, teacher: str) -> None:
    """Load an imported safetensors file into ``model``; DataError naming the file on any mismatch."""
    from distill.teachers.weights_file import read_teacher_safetensors

    path = Path(path)
    if not path.is_file():
        raise DataError(path, f"{teacher} weights not found (import them with `distill teachers import`)")
    state = read_teacher_safetensors(path, teacher)
    own = dict(model.state_dict())
    missing, extra = sorted(set(own) - set(state)), sorted(set(state) - set(own))
    if missing or extra:
        raise DataError(path, f"parameters do not match {teacher}: missing {missing[:5]}, unexpected {extra[:5]}")
    shapes = [f"{k} {tuple(state[k].shape)} != {tuple(v.shape)}" for k, v in own.items() if state[k].shape != v.shape]
    if shapes:
        raise DataError(path, f"mis-shaped parameters for {teacher}: {'; '.join(shapes[:5])}")
    model.load_state_dict(state, strict=True)
