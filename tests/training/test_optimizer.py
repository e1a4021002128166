"""The trainer's optimiser: Adam over all tensors at once, bit for bit torch's per-tensor Adam (committed cells
and shipped students retrain to their bytes)."""

import torch

from distill.student import build_student
from distill.training.loop import forward_loss, make_optimizer, train_step
from distill.training.losses import LossConfig
from tests.training.test_precision import _batch


def _weights_after(steps: int, make) -> torch.Tensor:
    torch.manual_seed(0)
    model = build_student("tiny").train()
    optim = make(model)
    b = _batch()
    for i in range(steps):
        for g in optim.param_groups:
            g["lr"] = 1e-4 * (i + 1)  # the loop sets the rate of every step
        train_step(model, model, optim, b, LossConfig("kitti"))
    return torch.cat([p.detach().flatten() for p in model.parameters()])


def test_make_optimizer_is_bit_for_bit_the_per_tensor_adam():
    ours = _weights_after(3, lambda m: make_optimizer(m, 1e-4))
    loop = _weights_after(3, lambda m: torch.optim.Adam(m.parameters(), lr=1e-4, betas=(0.9, 0.999), eps=1e-8,
                                                        foreach=False))
    start = _weights_after(0, lambda m: make_optimizer(m, 1e-4))
    assert not torch.equal(ours, start) and torch.equal(ours, loop)


def test_train_step_returns_the_forward_loss_before_its_update():
    torch.manual_seed(0)
    model = build_student("tiny").train()
    b = _batch()
    want = float(forward_loss(model, model, b, LossConfig("kitti"))[0])
    loss, logs, preds = train_step(model, model, make_optimizer(model, 1e-4), b, LossConfig("kitti"))
    assert float(loss) == want and len(preds) == 5
    assert float(forward_loss(model, model, b, LossConfig("kitti"))[0]) != want  # the step moved the weights
