"""Checkpoints → the model's parameters: princeton-vl's released ``.pth`` files, torchvision's, or an imported file.

Names: ``raft``, ``raft-small`` (princeton-vl/RAFT or torchvision) and ``raft-stereo``, ``raft-stereo-realtime``
(princeton-vl/RAFT-Stereo, whose keys are this model's but for the duplicates below). princeton-vl's files are
``torch.save`` of a ``DataParallel`` state dict: every key starts with ``module.``, and the norm of each block's
shortcut is stored twice (``layerL.0.norm3`` in RAFT and RAFT-Stereo's ``cnet``, ``norm4`` in RAFT-small, beside
``layerL.0.downsample.1``); the copy under ``downsample.1`` is the one kept. torchvision's ``raft_large`` /
``raft_small`` state dicts name the same tensors differently (``feature_encoder.convnormrelu.0`` for ``fnet.conv1``,
...; :data:`TV_RULES`). ``import_checkpoint`` checks every tensor against the model (a missing, unexpected or
mis-shaped key is refused with one line naming them) and writes a safetensors file for ``weights=``.
"""

from __future__ import annotations

import pickle
import re
from dataclasses import dataclass
from pathlib import Path

import torch

from distill.labels.atomic import atomic_path
from distill.labels.errors import DataError
from distill.labels.shard import sha256_file
from distill.student.checkpoint import UNPICKLING_REFUSED, unpickler_reason
from distill.teachers.raft.model import ARCHS, RAFT
from distill.teachers.raft.stereo_model import STEREO_ARCHS, RAFTStereo

FORMAT = "distill-raft-torch/1"
OPTIONAL = ".num_batches_tracked"  # BatchNorm's step counter: not read in eval mode, absent from some files

# torchvision name → princeton-vl name (applied in order, first match per rule)
TV_RULES: tuple[tuple[str, str], ...] = (
    (r"^feature_encoder\.", "fnet."),
    (r"^context_encoder\.", "cnet."),
    (r"^(fnet|cnet)\.convnormrelu\.0\.", r"\1.conv1."),
    (r"^(fnet|cnet)\.convnormrelu\.1\.", r"\1.norm1."),
    (r"\.convnormrelu(\d)\.0\.", r".conv\1."),
    (r"\.convnormrelu(\d)\.1\.", r".norm\1."),
    (r"^(fnet|cnet)\.conv\.", r"\1.conv2."),
    (r"^update_block\.motion_encoder\.convcorr(\d)\.0\.", r"update_block.encoder.convc\1."),
    (r"^update_block\.motion_encoder\.convflow(\d)\.0\.", r"update_block.encoder.convf\1."),
    (r"^update_block\.motion_encoder\.conv\.0\.", "update_block.encoder.conv."),
    (r"^update_block\.recurrent_block\.convgru(\d)\.conv([zrq])\.", r"update_block.gru.conv\2\1."),
    (r"^mask_predictor\.convrelu\.0\.", "update_block.mask.0."),
    (r"^mask_predictor\.conv\.", "update_block.mask.2."),
)


@dataclass(frozen=True)
class ImportReport:
    teacher: str
    out: Path
    source_format: str  # "princeton-vl" or "torchvision"
    tensors: int
    parameters: int
    sha256: str
    dropped: tuple[str, ...]  # duplicate copies left out


def build(name: str, device: str | torch.device = "cpu") -> RAFT | RAFTStereo:
    """The model of ``name`` (``raft``, ``raft-small``, ``raft-stereo``, ``raft-stereo-realtime``);
    ``device="meta"`` allocates nothing."""
    with torch.device(device):
        return RAFTStereo(name) if name in STEREO_ARCHS else RAFT(name)


def from_upstream(key: str, name: str) -> str | None:
    """A princeton-vl key (``module.`` stripped) → this model's key; None for a duplicate norm copy."""
    if name in STEREO_ARCHS:
        return None if re.match(r"^cnet\.layer\d\.0\.norm3\.", key) else key
    if re.match(r"^(fnet|cnet)\.layer\d\.0\.norm" + ("4" if ARCHS[name].small else "3") + r"\.", key):
        return None
    if ARCHS[name].small:
        return key
    return re.sub(r"^update_block\.gru\.conv([zrq])([12])\.",
                  lambda m: f"update_block.gru.{'horizontal' if m[2] == '1' else 'vertical'}.conv{m[1]}.", key)


def from_torchvision(key: str, name: str) -> str:
    """A torchvision key → the princeton-vl key of the same tensor."""
    for pattern, repl in TV_RULES:
        key = re.sub(pattern, repl, key)
    if ARCHS[name].small:
        key = re.sub(r"^update_block\.gru\.conv([zrq])1\.", r"update_block.gru.conv\1.", key)
    return key


def read_checkpoint(path: str | Path) -> dict[str, torch.Tensor]:
    """The state dict of a ``.pth`` file (loaded with ``weights_only``); DataError when it is not one."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "checkpoint not found")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:  # torch's text advises weights_only=False: running the file's code
        refused, reason = unpickler_reason(e)
        raise DataError(path, f"{UNPICKLING_REFUSED}: {reason}" if refused else
                        f"not a readable PyTorch checkpoint: UnpicklingError: {reason}") from None
    except Exception as e:  # a pickle that is not a tensor dict, a truncated file, ...
        raise DataError(path, f"not a readable PyTorch checkpoint: {type(e).__name__}: {e}") from None
    if isinstance(state, dict) and isinstance(state.get("state_dict"), dict):
        state = state["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise DataError(path, "not a state dict (a mapping of names to tensors)")
    return state


def convert(state: dict[str, torch.Tensor], name: str, path: str | Path) -> tuple[dict, str, tuple[str, ...]]:
    """Checkpoint tensors → (this model's state dict, source format, dropped duplicate keys); DataError on any
    missing, unexpected, mis-shaped or non-finite tensor, in one line."""
    keys = [k[len("module."):] if k.startswith("module.") else k for k in state]
    torchvision = name in ARCHS and any(k.startswith(("feature_encoder.", "context_encoder.")) for k in keys)
    ours, dropped = {}, []
    for raw, key in zip(state, keys, strict=True):
        up = from_torchvision(key, name) if torchvision else key
        mine = from_upstream(up, name)
        if mine is None:
            dropped.append(raw)
        else:
            ours[mine] = state[raw]
    want = {k: tuple(v.shape) for k, v in build(name, "meta").state_dict().items()}
    missing = [k for k in want if k not in ours and not k.endswith(OPTIONAL)]
    extra = [k for k in ours if k not in want]
    shapes = [f"{k} {list(ours[k].shape)} (expected {list(s)})" for k, s in want.items()
              if k in ours and tuple(ours[k].shape) != s]
    problems = []
    for label, items in (("missing", missing), ("unexpected", extra), ("mis-shaped", shapes)):
        if items:
            shown = ", ".join(items[:6]) + (", …" if len(items) > 6 else "")
            problems.append(f"{len(items)} {label}: {shown}")
    if problems:
        raise DataError(path, f"not a {name} checkpoint ({len(want)} tensors expected): " + "; ".join(problems))
    bad = [k for k, v in ours.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise DataError(path, f"non-finite values in {', '.join(bad[:6])}")
    out = {k: ours[k].detach().to(torch.float32 if ours[k].is_floating_point() else ours[k].dtype).contiguous()
           for k in want if k in ours}
    return out, "torchvision" if torchvision else "princeton-vl", tuple(dropped)


def import_checkpoint(name: str, checkpoint: str | Path, out: str | Path) -> ImportReport:
    """Convert the checkpoint at ``checkpoint`` into a safetensors file of ``name``'s parameters (atomically)."""
    from safetensors.torch import save_file

    state, fmt, dropped = convert(read_checkpoint(checkpoint), name, checkpoint)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        save_file(state, str(tmp), metadata={"format": FORMAT, "teacher": name, "source_format": fmt})
    params = sum(v.numel() for k, v in state.items() if v.is_floating_point() and ".running_" not in k)
    return ImportReport(name, out, fmt, len(state), params, sha256_file(out), dropped)


def load_weights(model: RAFT | RAFTStereo, path: str | Path, name: str) -> None:
    """Load ``path`` into ``model``: a safetensors file from :func:`import_checkpoint`, or a princeton-vl /
    torchvision ``.pth`` converted on the fly. DataError naming the file on any mismatch."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, f"{name} weights not found")
    if path.suffix == ".safetensors":
        from distill.teachers.weights_file import read_teacher_safetensors

        state, _, _ = convert(read_teacher_safetensors(path, name), name, path)
    else:
        state, _, _ = convert(read_checkpoint(path), name, path)
    model.load_state_dict(state, strict=False)
