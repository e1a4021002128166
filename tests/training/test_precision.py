"""bf16 autocast training (what [loop] precision = "auto" picks on a CPU with native bf16) against fp32: one step's
loss and gradients within the tolerance docs/speed.md states."""

import torch

from distill.student import build_student
from distill.training.loop import forward_loss
from distill.training.losses import LossConfig

LOSS_RTOL, GRAD_RTOL = 1e-3, 2e-2  # docs/speed.md: measured 7e-5 and 5e-3 on tiny at 128×64


def _batch(w: int = 128, h: int = 64, n: int = 2) -> dict:
    g = torch.Generator().manual_seed(0)
    b = {k: torch.rand(n, 3, h, w, generator=g) for k in ("l1", "r1", "l2", "r2")}
    b["d1"] = torch.rand(n, 1, h, w, generator=g) * 30 + 1
    b["d2"] = b["d1"] * 0.95
    b["flow"] = torch.randn(n, 2, h, w, generator=g) * 5
    valid = torch.rand(n, 1, h, w, generator=g) > 0.5
    return {**b, "valid_d1": valid, "valid_d2": valid, "valid_flow": valid}


def _loss_and_grad(model, b, precision):
    model.zero_grad(set_to_none=True)
    loss = forward_loss(model, model, b, LossConfig("kitti"), precision)[0]
    loss.backward()
    return loss.detach(), torch.cat([p.grad.flatten() for p in model.parameters()])


def test_a_bf16_step_stays_within_tolerance_of_fp32():
    torch.manual_seed(0)
    model = build_student("tiny").train()
    b = _batch()
    l32, g32 = _loss_and_grad(model, b, "fp32")
    l16, g16 = _loss_and_grad(model, b, "bf16")
    assert l16.dtype == torch.float32  # the loss is summed in fp32 whatever the forward ran in
    assert abs(float(l16 - l32)) <= LOSS_RTOL * abs(float(l32))
    rel = float((g16 - g32).norm() / g32.norm())
    assert 0 < rel <= GRAD_RTOL  # > 0: the bf16 forward did run in bf16


def test_the_encoder_runs_in_fp32_under_autocast():
    model = build_student("tiny").eval()
    seen = {}

    def record(name, pick):
        def hook(module, inputs, output):
            seen[name] = pick(output).dtype  # returns None: the output stays as it is
        return hook

    model.encoder.register_forward_hook(record("enc", lambda o: o[1]))
    model.estimators["2"].register_forward_hook(record("est", lambda o: o[0]))
    model.backend = "reference"  # the estimators as modules, so the hook sees them
    x = torch.rand(1, 3, 64, 128)
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16):
        model(x, x, x, x)
    assert seen == {"enc": torch.float32, "est": torch.bfloat16}


def test_a_bf16_step_survives_the_dilated_conv_that_crashes_onednn():
    """The context nets' dilated convs at the level-2 map of a 448×192 crop (48×112): in bf16 on channels_last,
    oneDNN's backward killed the process on an AVX-512 bf16 CPU (benchmarks/dilated_bf16_repro.py), so they run
    in fp32 under autocast; a subprocess, so that a crash fails this test and not the session."""
    import subprocess
    import sys

    code = """
import torch
from distill.student import build_student
from distill.training.loop import make_optimizer, train_step
from distill.training.losses import LossConfig
from tests.training.test_precision import _batch
torch.manual_seed(0)
model = build_student("tiny").train()
optim = make_optimizer(model, 1e-4)
b = _batch(448, 192, 1)
for _ in range(2):
    train_step(model, model, optim, b, LossConfig("kitti"), "bf16")
with torch.autocast("cpu", dtype=torch.bfloat16):
    out = model.refiners["d1"].net[1][0](torch.rand(1, 32, 8, 8).to(memory_format=torch.channels_last))
print(out.dtype)
"""
    from tests.conftest import REPO

    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=REPO)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["torch.float32"]  # the dilated conv left autocast
