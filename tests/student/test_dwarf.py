"""DWARF: exact parameter counts, output pyramid, gradients, unit conversions, predict padding."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from distill.labels.errors import ConfigError
from distill.student import BACKENDS, VARIANTS, build_student, from_model_units, resize_bilinear_tf1, to_model_units
from distill.student.info import params_by_part, student_info

torch.set_num_threads(1)

PARAMS = {"full": 19_618_196, "dense-3dcorr": 15_869_008, "dense": 13_500_892, "baseline": 5_055_296}


@pytest.mark.parametrize("variant", sorted(PARAMS))
def test_exact_parameter_counts(variant):
    assert sum(p.numel() for p in build_student(variant).parameters()) == PARAMS[variant]


def test_per_level_counts_of_full_match_spec():
    parts = params_by_part(build_student("full"))
    assert parts["encoder"] == 1_665_804 and parts["level6"] == 2_436_668 and parts["level5"] == 3_233_628
    assert parts["level4"] == 3_046_108 and parts["level3"] == 2_858_588
    assert parts["level2"] + parts["refine"] == 6_377_400 and parts["refine"] == 3_749_188


def test_flops_include_correlations():
    d = student_info("tiny", (64, 64))
    # tiny, radius 3: per level 2·px·(2·7·C + 49·C + 49·7); level k has (64/2^k)² px
    levels = zip((2, 3, 4, 5, 6), (12, 16, 24, 32, 48), strict=True)
    expect = sum(2 * (64 >> k) ** 2 * (2 * 7 * c + 49 * c + 49 * 7) for k, c in levels)
    assert d["flops_correlation"] == expect
    assert d["flops_total"] == d["flops_counted"] + expect and d["flops_counted"] > 10 * expect


def test_rz1_width():
    # docs/student.md: r_z = 1 gives a 243-channel 3D volume and 24.91 M parameters.
    m = build_student("full", rz=1)
    assert m.corr_channels == 9 + 9 + 243 + 81
    assert round(sum(p.numel() for p in m.parameters()) / 1e6, 2) == 24.91


@pytest.mark.parametrize("variant", ["tiny", "baseline"])
def test_forward_pyramid_and_gradients(variant):
    torch.manual_seed(0)
    m = build_student(variant)
    imgs = [torch.rand(1, 3, 64, 128) for _ in range(4)]
    outs = m(*imgs)
    assert [tuple(o.shape) for o in outs] == [(1, 4, 64 >> k, 128 >> k) for k in (2, 3, 4, 5, 6)]
    assert all(torch.isfinite(o).all() for o in outs)
    sum(o.square().mean() for o in outs).backward()
    missing = [n for n, p in m.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert missing == []
    assert sum(p.grad.abs().sum() for p in m.parameters()) > 0


def test_forward_rejects_bad_size():
    with pytest.raises(ValueError, match="divisible by 64"):
        build_student("tiny")(*[torch.rand(1, 3, 60, 128)] * 4)


def test_unknown_variant_and_field():
    with pytest.raises(ConfigError, match="unknown DWARF variant"):
        build_student("huge")
    with pytest.raises(ConfigError, match="unknown DWARF config fields"):
        build_student("tiny", widht=3)
    with pytest.raises(ConfigError, match="unknown correlation impl 'row'"):
        build_student("tiny", corr_impl="row")
    assert build_student("tiny", corr_impl="rows").config.corr_impl == "rows"
    assert set(VARIANTS) == {"full", "dense-3dcorr", "dense", "baseline", "tiny"}


def test_backend_is_a_checked_switch_outside_the_state():
    m = build_student("tiny")
    assert BACKENDS == ("fused", "reference") and m.backend == "fused"
    keys = set(m.state_dict())
    m.backend = "reference"
    assert set(m.state_dict()) == keys
    with pytest.raises(ValueError, match="unknown DWARF backend 'fast'"):
        m.backend = "fast"


def test_reference_backend_runs_each_context_net_on_its_heads_zeta():
    torch.manual_seed(0)
    m = build_student("tiny").eval()
    seen = {}
    for name, net in m.refiners.items():
        net.register_forward_hook(lambda mod, args, out, name=name: seen.update({name: (args[0], out)}))
    imgs = [torch.rand(1, 3, 64, 128) for _ in range(4)]
    with torch.no_grad():
        m(*imgs)
        assert seen == {}  # fused: the estimator evaluates each net's first conv with the heads
        m.backend = "reference"
        sf2 = m(*imgs)[0]
        est = m.estimators["2"]
        _, zetas, _ = est(torch.zeros(1, est.backbone.layers[0][0].in_channels, 16, 32))
    assert sorted(seen) == ["d1", "d12", "flow"]
    assert {n: tuple(z.shape) for n, (z, _) in seen.items()} == {n: tuple(z.shape) for n, z in zetas.items()}
    assert [seen[n][1].shape[1] for n in ("d1", "d12", "flow")] == [1, 1, 2]
    assert all(float(out.abs().max()) > 0 for _, out in seen.values()) and torch.isfinite(sf2).all()


def test_model_units_round_trip():
    g = torch.Generator().manual_seed(3)
    d1, d2 = torch.rand(2, 1, 8, 16, generator=g) * 50, torch.rand(2, 1, 8, 16, generator=g) * 50
    flow = torch.randn(2, 2, 8, 16, generator=g) * 30
    t = to_model_units(d1, d2, flow)
    assert t.shape == (2, 4, 8, 16)
    assert (t[:, :2] <= 0).all()  # DWARF predicts negative disparities
    torch.testing.assert_close(t[:, 2:], flow / 20)
    back = from_model_units(t)
    torch.testing.assert_close(back["d1"], d1)
    torch.testing.assert_close(back["d2"], d2)
    torch.testing.assert_close(back["flow"], flow)
    up = from_model_units(t, (32, 64))
    assert up["flow"].shape == (2, 2, 32, 64)
    # values are not rescaled by the resize (they are full-resolution px already); legacy mapping: dst 4i <- src i
    torch.testing.assert_close(up["d1"][..., ::4, ::4], d1)


def test_resize_bilinear_tf1_legacy_mapping():
    x = torch.arange(4.0).view(1, 1, 1, 4)
    out = resize_bilinear_tf1(x, (1, 8))
    # src = dst * 0.5: 0, .5, 1, 1.5, 2, 2.5, 3, 3 (clamped at the last pixel)
    torch.testing.assert_close(out.flatten(), torch.tensor([0, 0.5, 1, 1.5, 2, 2.5, 3, 3.0]))


def test_predict_pads_and_crops():
    torch.manual_seed(0)
    m = build_student("tiny").eval()
    imgs = [torch.rand(1, 3, 50, 100) for _ in range(4)]
    out = m.predict(*imgs)
    assert out["d1"].shape == (1, 1, 50, 100) and out["d2"].shape == (1, 1, 50, 100)
    assert out["flow"].shape == (1, 2, 50, 100)
    assert (out["d1"] >= 0).all() and torch.isfinite(out["flow"]).all()
    # equals the manual path: reflect pad 7/7 rows, 14/14 cols, forward, x20, negate, crop
    pad = [torch.nn.functional.pad(x, (14, 14, 7, 7), mode="reflect") for x in imgs]
    with torch.no_grad():
        ref = from_model_units(m(*pad)[0], (64, 128))
    torch.testing.assert_close(out["flow"], ref["flow"][..., 7:57, 14:114])
    torch.testing.assert_close(out["d1"], ref["d1"][..., 7:57, 14:114].clamp_min(0))


def test_warp_quirks():
    from distill.student.warp import warp_backward, warp_horizontal

    f = torch.arange(20.0).view(1, 1, 4, 5)
    w = warp_horizontal(f, torch.full((1, 1, 4, 5), -1.0))  # sample x - 1
    assert (w[0, 0, :3, 1:4] == f[0, 0, :3, 0:3]).all()
    assert (w[0, 0, :, 0] == 0).all() and (w[0, 0, 3] == 0).all()  # out of range and last row -> 0
    b = warp_backward(f, torch.full((1, 2, 4, 5), 10.0))  # far outside -> border replicate
    assert (b == f[0, 0, 3, 4]).all()


def test_tiny_trains():
    """A few Adam steps on one shifted-texture scene (D1 = 4, D2 = 5, flow = (2, 0) px) cut the loss sharply."""
    torch.manual_seed(0)
    tex = torch.nn.functional.avg_pool2d(torch.rand(1, 3, 64, 96), 3, 1, 1)
    l1, r1 = tex[..., 8:72], tex[..., 12:76]  # R1(x) = L1(x + 4): disparity 4
    l2, r2 = tex[..., 6:70], tex[..., 11:75]  # L2(x) = L1(x − 2): flow u = 2; R2(x) = L2(x + 5): D2 = 5
    target = to_model_units(torch.full((1, 1, 64, 64), 4.0), torch.full((1, 1, 64, 64), 5.0),
                            torch.tensor([2.0, 0.0]).view(1, 2, 1, 1).expand(1, 2, 64, 64))
    m = build_student("tiny")
    opt = torch.optim.Adam(m.parameters(), lr=2e-3)
    losses = []
    for _ in range(8):
        outs = m(l1, r1, l2, r2)
        loss = sum((o - target[..., : o.shape[-2], : o.shape[-1]]).abs().mean() for o in outs)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0], losses


# Outputs of the literal evaluation (`shift` correlation, unfused estimator), stored with these seeds. Both
# backends reproduce them up to float summation order (the fused heads and the banded correlation reorder sums);
# tests/student/test_dwarf_pinned.py pins the default backend's exact bits.
REF = Path(__file__).parent / "data" / "dwarf_ref_outputs.pt"
_REF_BUILD = {  # "tiny" in the official formulation (Xavier init, raw-feature correlation) the file was made with
    "tiny": lambda: build_student("tiny", init="xavier", cosine=False),
    "full": lambda: build_student("full"),
    "baseline_small": lambda: build_student("baseline", enc_channels=(8, 12, 16, 24, 32, 48), est_channels=(32, 32, 24),
                                            head_channels=(16, 8), radius=3),
}


def _ref_inputs():
    g = torch.Generator().manual_seed(1)
    return [torch.rand(1, 3, 64, 128, generator=g) for _ in range(4)]


@pytest.mark.parametrize("variant", sorted(_REF_BUILD))
@pytest.mark.parametrize("backend", BACKENDS)
def test_both_backends_match_the_float_reference(variant, backend):
    ref = torch.load(REF, weights_only=True)
    torch.manual_seed(0)
    m = _REF_BUILD[variant]()
    m.backend = backend
    with torch.no_grad():
        outs = m(*_ref_inputs())
    for i, o in enumerate(outs):
        r = ref[f"{variant}/{i}"]
        assert float((o - r).abs().max()) <= 2e-5 * float(r.abs().max()), (variant, i)
    with torch.inference_mode():  # the cached stacked weights give the same result, channels_last too
        m = m.to(memory_format=torch.channels_last)
        o2 = m(*[x.contiguous(memory_format=torch.channels_last) for x in _ref_inputs()])[0]
    torch.testing.assert_close(o2, ref[f"{variant}/0"], rtol=0, atol=2e-5 * float(ref[f"{variant}/0"].abs().max()))


def test_backends_agree_in_gradients_and_the_fused_cache_follows_the_weights():
    # float64: in fp32 the refinement nets' small, cancelling gradients differ by ~1 % between summation orders
    torch.manual_seed(0)
    a, b = build_student("tiny").double(), build_student("tiny", corr_impl="shift").double()
    b.load_state_dict(a.state_dict())
    b.backend = "reference"
    imgs = [x.double() for x in _ref_inputs()]
    for m in (a, b):
        sum(o.square().mean() for o in m(*imgs)).backward()
    for (n, pa), pb in zip(a.named_parameters(), b.parameters(), strict=True):
        assert float((pa.grad - pb.grad).norm()) <= 1e-10 * float(pb.grad.norm()), n
    with torch.inference_mode():
        before = a(*imgs)[0]
        with torch.no_grad():
            for p in a.parameters():
                p.mul_(0.5)  # bumps the versions: the stacked-weight cache must not serve stale weights
        after = a(*imgs)[0]
        b.load_state_dict(a.state_dict())
        torch.testing.assert_close(after, b(*imgs)[0], rtol=1e-10, atol=1e-12)
    assert not torch.allclose(before, after)


@pytest.mark.parametrize("variant", ["tiny", "baseline"])
def test_every_conv_runs_channels_last_on_nchw_inputs(variant, monkeypatch):
    # oneDNN's 3x3 convs run 1.2-1.5x faster on channels_last (docs/student.md): the model converts its input
    # once, and warps, upsampled maps and the fused estimator must not fall back to NCHW on the way
    import torch.nn.functional as F

    seen = []
    real = F.conv2d

    def spy(x, *args, **kwargs):
        seen.append(x.is_contiguous(memory_format=torch.channels_last) and (x.shape[1] == 1 or not x.is_contiguous()))
        return real(x, *args, **kwargs)

    monkeypatch.setattr(F, "conv2d", spy)
    torch.manual_seed(0)
    model = build_student(variant).eval()
    imgs = [torch.rand(1, 3, 128, 1280) for _ in range(4)]  # level 6 is 2×20: the band's 7-wide tiles pad it
    with torch.inference_mode():
        outs = model(*imgs)
    assert len(seen) > 20 and all(seen)
    assert all(o.is_contiguous(memory_format=torch.channels_last) for o in outs)


def test_cosine_correlation_ignores_the_feature_scale():
    """DwarfConfig.cosine: the cost volume of unit feature vectors, so scaling a view's features changes nothing;
    the raw (official) volume scales with them. Both backends agree on the cosine network."""
    torch.manual_seed(0)
    feats = [torch.randn(1, 12, 8, 16) for _ in range(4)]
    for cosine in (True, False):
        m = build_student("tiny", cosine=cosine)
        base = m.cost_volume(*feats)
        scaled = m.cost_volume(feats[0], feats[1] * 10, feats[2] * 10, feats[3] * 10)
        same = torch.allclose(base, scaled, atol=1e-6)
        assert same == cosine, cosine
    unit = [torch.nn.functional.normalize(f, dim=1) for f in feats]
    torch.testing.assert_close(build_student("tiny", cosine=True).cost_volume(*feats),
                               build_student("tiny", cosine=False).cost_volume(*unit))
    m = build_student("tiny")
    assert m.config.cosine and m.config.init == "kaiming"
    outs = {}
    for backend in BACKENDS:
        m.backend = backend
        with torch.no_grad():
            outs[backend] = m(*_ref_inputs())[0]
    a, b = outs.values()
    torch.testing.assert_close(a, b, rtol=0, atol=2e-5 * float(b.abs().max()))
