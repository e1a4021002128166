"""The student under torch.compile: one graph per precision, no graph breaks.

Without autograd the fused levels cache their stacked weights (distill/student/fused_cache.py); traced by dynamo,
the cache's comparisons broke the graph at every estimator and rebuilt it on each call: 148 graphs for tiny where
2 are needed, and the compiled bf16 forward ran twice as slow as with the cache bypassed (dev VM, 128×256).
backend="eager" runs dynamo only (no code generation), so the check takes seconds and needs no compiler.
"""

from __future__ import annotations

import torch
import torch._dynamo
from torch._dynamo.utils import counters

from distill.student import build_student


def test_compiled_forward_has_one_graph_per_precision_and_no_breaks():
    torch._dynamo.reset()
    counters.clear()
    model = build_student("tiny").eval().to(memory_format=torch.channels_last)
    g = torch.Generator().manual_seed(0)
    imgs = [torch.rand(1, 3, 64, 128, generator=g).contiguous(memory_format=torch.channels_last) for _ in range(4)]

    def compiled(dtype):
        def fwd(*x):
            with torch.autocast("cpu", dtype=dtype, enabled=dtype is not None):
                return model(*x)[0]
        return torch.compile(fwd, backend="eager")

    with torch.inference_mode():
        ref = model(*imgs)[0]
        for dtype in (None, torch.bfloat16):
            fn = compiled(dtype)
            outs = [fn(*imgs) for _ in range(2)]  # the second call is where the cached weights are compared
            if dtype is None:
                torch.testing.assert_close(outs[1], ref)
    assert dict(counters["graph_break"]) == {}
    assert counters["stats"]["unique_graphs"] == 2
    torch._dynamo.reset()
