"""DWARF's default path pinned bit for bit: outputs (no_grad and with autograd) and parameter gradients.

Every output tensor and every parameter gradient of a seeded network on a seeded 2×3×64×128 input must equal
the stored reference exactly (``torch.equal``; gradients by the sha256 of their bytes). A rewrite of the model
that changes any bit (a reordered sum, a different conv split) fails here; a deliberate numerical change
regenerates the reference with ``python -m tests.student.test_dwarf_pinned``. One math thread: oneDNN's
reductions may split differently with more. Bits depend on the kernels the CPU dispatches to, so the exact
comparison runs where the reference's machine key (torch version, ATen's CPU capability, CPU model) matches;
elsewhere outputs and gradient norms must agree to float rounding (rtol 1e-4).
"""

from __future__ import annotations

import hashlib
import platform
from pathlib import Path

import pytest
import torch

from distill.student import build_student

REF = Path(__file__).parent / "data" / "dwarf_pinned.pt"
TINY_WIDTHS = {"enc_channels": (8, 12, 16, 24, 32, 48), "est_channels": (32, 32, 24), "head_channels": (16, 8),
               "refine_channels": (32, 32, 32, 24, 16, 8), "radius": 3}
CASES = {  # name -> (variant, overrides)
    "tiny": ("tiny", {"init": "xavier", "cosine": False}),  # the official formulation at tiny widths
    "tiny_cosine": ("tiny", {}),  # the variant as defined: He init, correlation of unit features
    "baseline_small": ("baseline", {k: v for k, v in TINY_WIDTHS.items() if k != "refine_channels"}),
    "full": ("full", {}),
}


def _inputs() -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(7)
    return [torch.rand(2, 3, 64, 128, generator=g) for _ in range(4)]


def machine_key() -> str:
    """What decides the kernels' rounding: torch version, ATen's dispatch level, the CPU model."""
    model = platform.processor()
    try:
        model = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                     if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"torch {torch.__version__} | {torch.backends.cpu.get_cpu_capability()} | {model}"


def _sha(t: torch.Tensor) -> str:
    return hashlib.sha256(t.detach().contiguous().numpy().tobytes()).hexdigest()


def run_case(name: str) -> dict:
    """{"eval/k", "train/k": level outputs (finest first), "grad/<param>": sha256 of its gradient,
    "gnorm/<param>": its L2 norm (float64)}."""
    variant, overrides = CASES[name]
    torch.manual_seed(0)
    model = build_student(variant, **overrides)
    imgs = _inputs()
    out: dict = {}
    with torch.no_grad():
        for k, o in enumerate(model(*imgs)):
            out[f"eval/{k}"] = o.clone()
    outs = model(*imgs)
    for k, o in enumerate(outs):
        out[f"train/{k}"] = o.detach().clone()
    sum(o.square().mean() for o in outs).backward()
    for n, p in model.named_parameters():
        out[f"grad/{n}"] = _sha(p.grad)
        out[f"gnorm/{n}"] = p.grad.double().norm()
    return out


@pytest.fixture
def single_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("name", sorted(CASES))
def test_outputs_and_gradients_are_bit_identical(name, single_thread):
    stored = torch.load(REF, weights_only=True)
    ref, exact = stored[name], stored["machine"] == machine_key()
    got = run_case(name)
    assert sorted(got) == sorted(ref)  # the same outputs and the same parameter names
    changed = []
    for key, r in ref.items():
        g = got[key]
        if isinstance(r, str):
            same = g == r or not exact  # a gradient's bytes: only on the reference's machine
        elif exact:
            same = g.dtype == r.dtype and g.shape == r.shape and torch.equal(g, r)
        else:
            same = g.dtype == r.dtype and g.shape == r.shape and torch.allclose(
                g, r, rtol=1e-4, atol=1e-4 * float(r.abs().max()))
        if not same:
            changed.append(key if isinstance(r, str) else f"{key} (max |diff| {float((g - r).abs().max()):.3g})")
    assert changed == [], f"{'exact' if exact else 'close'} comparison on {machine_key()}"
    # the no-grad path (cached stacked weights, one accumulator) and the autograd one agree to float rounding
    for k in range(5):
        scale = float(ref[f"eval/{k}"].abs().max())
        assert scale > 0
        torch.testing.assert_close(ref[f"train/{k}"], ref[f"eval/{k}"], rtol=0, atol=1e-5 * scale)


def main() -> None:
    torch.set_num_threads(1)
    torch.save({"machine": machine_key(), **{name: run_case(name) for name in CASES}}, REF)
    print(f"wrote {REF}")


if __name__ == "__main__":
    main()
