"""The stacked weights of a fused level without autograd (fused.py): kept between calls, restacked when stale.

Stacking one source's weights is a strided copy of its consumers' weight slices; per call it costs about as much as
a small conv: restacking on every no-grad forward made tiny 4 % slower at 2×3×128×320 and 17 % at 1×3×64×128, full
4 % at 2×3×128×320 (1 thread, AMD EPYC, interleaved). With autograd on (training) the weights are stacked on every
call, inside the graph, so that the gradients reach the parameters; under torch.compile the compiled graph stacks
them itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn

Stacked = tuple[torch.Tensor, torch.Tensor]  # (weight, bias)


def channels_last(x: torch.Tensor) -> bool:
    """x is a 4-d tensor in channels_last memory layout."""
    return x.dim() == 4 and x.is_contiguous(memory_format=torch.channels_last)


@dataclass(frozen=True, eq=False)
class _Entry:
    params: tuple[nn.Parameter, ...]
    versions: tuple[int, ...]
    layout: tuple
    stacked: Stacked

    def valid(self, params: list[nn.Parameter], layout: tuple) -> bool:
        return (self.layout == layout and len(params) == len(self.params)
                and all(p is q and p._version == v for p, q, v in zip(params, self.params, self.versions, strict=True)))


class StackedCache:
    """Stacked (weight, bias) pairs by key, each valid while the parameters it was stacked from are the same
    Parameter objects at the same ``_version`` and the input it serves has the same device, dtype, memory layout
    and CPU autocast dtype (the cached copy is laid out and cast for it).

    An optimizer step, ``load_state_dict`` and every in-place write to a parameter bump its version counter and so
    restack. A change that bypasses the counter, a write through ``.data`` or a module conversion (``.to()``,
    ``.half()``, ``.double()`` replace the parameters' ``.data``), needs ``clear()``; DWARF calls it from
    ``_apply``, which every module conversion goes through.
    """

    def __init__(self) -> None:
        self._entries: dict[str, _Entry] = {}

    def get(self, key: str, params: list[nn.Parameter], stack: Callable[[], Stacked], like: torch.Tensor) -> Stacked:
        """The entry ``key`` for an input like ``like``, from ``stack()`` when missing or stale."""
        cpu_autocast = like.device.type == "cpu" and torch.is_autocast_enabled("cpu")
        cast = torch.get_autocast_dtype("cpu") if cpu_autocast else None
        fmt = torch.channels_last if channels_last(like) else torch.contiguous_format
        layout = (like.device, like.dtype, fmt, cast)
        hit = self._entries.get(key)
        if hit is None or not hit.valid(params, layout):
            w, b = stack()
            if cast is not None:  # autocast would otherwise cast the stacked weights again on every call
                w, b = w.to(cast), b.to(cast)
            stacked = (w.contiguous(memory_format=fmt), b.contiguous())
            hit = _Entry(tuple(params), tuple(p._version for p in params), layout, stacked)
            self._entries[key] = hit
        return hit.stacked

    def clear(self) -> None:
        """Drop every entry (the next ``get`` of each restacks)."""
        self._entries.clear()
