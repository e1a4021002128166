"""benchmarks/peak.py: the FLOPs it counts for a known layer, and the theoretical peak's arithmetic."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from benchmarks import peak


def test_counted_flops_of_a_conv_forward_and_backward():
    x = torch.rand(2, 8, 16, 24, requires_grad=True)
    w = torch.rand(12, 8, 3, 3, requires_grad=True)
    n = peak.counted_flops(lambda: F.conv2d(x, w, padding=1).sum())
    assert n["forward"] == 2 * 2 * 12 * 8 * 9 * 16 * 24
    assert n["backward"] == 2 * n["forward"]  # the input's gradient and the weights'


def test_theoretical_peak_is_cores_times_clock_times_flops_per_cycle(monkeypatch):
    monkeypatch.setattr(peak, "_cpu_kind", lambda: "zen5")
    monkeypatch.setattr(peak, "_clock_ghz", lambda: 2.5)
    assert peak.theoretical_peak(2) == {"kind": "zen5", "clock_ghz": 2.5, "cores": 2, "fp32_gflops": 320.0,
                                        "bf16_gflops": 640.0}
    monkeypatch.setattr(peak, "_cpu_kind", lambda: "avx2")
    assert peak.theoretical_peak(1)["bf16_gflops"] is None  # no bf16 arithmetic on AVX2
    monkeypatch.setattr(peak, "_cpu_kind", lambda: None)
    assert peak.theoretical_peak(1) is None


def test_a_quick_probe_row_is_a_positive_rate():
    rows = peak.probe(1, reps=1, quick=True)
    assert {r["op"] for r in rows} == {"matmul", "conv3x3_channels_last"}
    assert {r["precision"] for r in rows} == {"fp32", "bf16"} and all(r["gflops"] > 0 for r in rows)
