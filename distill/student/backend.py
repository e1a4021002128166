"""How a DWARF forward is evaluated: ``model.backend``, "fused" (the default) or "reference".

Both compute the same function of the same parameters (a test checks that they agree to float rounding):

- ``reference``: the network as written in model.py, on the tensors as given (NCHW): each estimator builds its
  dense concatenations and each head's ζ, and the context network runs on ζ.
- ``fused``: the network runs channels_last (oneDNN's 3×3 convs are 1.2-1.5× faster on it, and the ``band``
  correlation needs no permute copy; docs/student.md), and each estimator, with the first conv of the context
  network that reads its ζ, is evaluated by fused.py as one conv per source, never building a concatenation.

The backend is not state: checkpoints and state_dicts are the same under both.
"""

from __future__ import annotations

import torch

FUSED, REFERENCE = "fused", "reference"
BACKENDS = (FUSED, REFERENCE)


def check_backend(name: str) -> str:
    """name, or ValueError when it is not one of BACKENDS."""
    if name not in BACKENDS:
        raise ValueError(f"unknown DWARF backend {name!r}; expected one of {BACKENDS}")
    return name


def network_layout(x: torch.Tensor, backend: str) -> torch.Tensor:
    """The network's input in the memory layout the backend runs in (channels_last for ``fused``)."""
    return x.contiguous(memory_format=torch.channels_last) if backend == FUSED else x
