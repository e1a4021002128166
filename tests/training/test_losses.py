import pytest
import torch

from distill.training.losses import LossConfig, ft3d_loss, kitti_loss, masks4, targets, total_loss


def test_kitti_loss_value_sums_pixels_masks_and_weights():
    b, h, w = 2, 64, 128
    d1 = torch.full((b, 1, h, w), 10.0)
    d2 = torch.full((b, 1, h, w), 20.0)
    flow = torch.full((b, 2, h, w), 4.0)
    t = targets(d1, d2, flow)
    assert torch.allclose(t[:, 0], torch.tensor(-0.5)) and torch.allclose(t[:, 2], torch.tensor(0.2))
    valid = torch.ones(b, 1, h, w, dtype=torch.bool)
    valid_half = valid.clone()
    valid_half[..., : w // 2] = False
    mask = masks4(valid, valid_half, valid)
    preds = [torch.zeros(b, 4, h // 4, w // 4), torch.zeros(b, 4, h // 8, w // 8)]
    terms = kitti_loss(preds, t, mask, LossConfig())
    want = 0.001 * h * w * (0.5 + 1.0 * 0.5 + 0.5 * (0.2 + 0.2))
    assert list(terms) == ["level2"] and float(terms["level2"]) == pytest.approx(want, rel=1e-5)


def test_ft3d_loss_uses_every_level_with_its_alpha():
    t = torch.ones(1, 4, 256, 256)
    preds = [torch.zeros(1, 4, 256 // 2**k, 256 // 2**k) for k in range(2, 7)]
    terms = ft3d_loss(preds, t, LossConfig(form="ft3d"))
    for k, a in zip(range(2, 7), (0.005, 0.01, 0.02, 0.08, 0.32), strict=True):
        n = (256 // 2**k) ** 2
        assert float(terms[f"level{k}"]) == pytest.approx(a * n * 3.0)


def test_total_loss_of_the_ft3d_form_is_its_levels_plus_weight_decay():
    """total_loss hands the FT3D form the pyramid and the full-size target, in that order, and ignores the mask."""
    m = torch.nn.Linear(1, 1, bias=False)
    with torch.no_grad():
        m.weight.fill_(0.5)
    t = torch.ones(1, 4, 256, 256)
    preds = [torch.zeros(1, 4, 256 // 2**k, 256 // 2**k) for k in range(2, 7)]
    loss, logs = total_loss(m, preds, t, torch.zeros_like(t), LossConfig(form="ft3d"))
    data = sum(a * (256 // 2**k) ** 2 * 3.0 for k, a in zip(range(2, 7), (0.005, 0.01, 0.02, 0.08, 0.32), strict=True))
    assert logs["data"] == pytest.approx(data)
    assert float(loss.detach()) == pytest.approx(data + 4e-4 * 0.25)


def test_weight_decay_sums_squares_of_all_parameters():
    m = torch.nn.Linear(3, 2)
    with torch.no_grad():
        m.weight.fill_(1.0)
        m.bias.fill_(2.0)
    t = torch.zeros(1, 4, 64, 64)
    loss, logs = total_loss(m, [torch.zeros(1, 4, 16, 16)], t, torch.ones_like(t), LossConfig())
    assert logs["weight_decay"] == pytest.approx(4e-4 * (6 + 8))
    assert float(loss.detach()) == pytest.approx(logs["weight_decay"])
