import numpy as np
import pytest
import torch

from distill.training.data import StepSampler, TrainDataset
from distill.training.loop import Hooks, LoopConfig, train
from distill.training.stages import ScheduleConfig, build_schedule
from tests.training._fake import WarpedTexture

STAGES = build_schedule("px-then-gt", "smoke", ScheduleConfig(steps=3, gt_steps=2, batch=2, crop=(128, 64),
                                                              pad_to=(128, 64)))


@pytest.fixture(autouse=True)
def one_thread():
    """1 torch thread: on the 2 shared cores 2 threads per pytest worker run several times slower (oversubscribed)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _ds(si, stage):
    return TrainDataset(WarpedTexture(5, seed=si), stage.augment, seed=3, salt=si)


def _model():
    from distill.student import build_student

    torch.manual_seed(0)
    return build_student("tiny")


def test_sampler_is_a_function_of_step_and_shards_ranks():
    full = StepSampler(7, 4, 5, seed=1)
    assert [k for k in full] == [full.keys(s) for s in range(5)]
    assert list(StepSampler(7, 4, 5, seed=1, start_step=3)) == [full.keys(3), full.keys(4)]
    r0, r1 = StepSampler(7, 2, 5, seed=1, rank=0, world=2), StepSampler(7, 2, 5, seed=1, rank=1, world=2)
    for s in range(5):
        assert r0.keys(s) + r1.keys(s) == full.keys(s)
    firsts = [k[0] for s in range(7) for k in StepSampler(7, 1, 7, seed=1).keys(s)]
    assert sorted(firsts) == list(range(7))  # one epoch visits every sample once


def test_dataset_item_is_deterministic_per_key():
    ds = _ds(0, STAGES[0])
    a, b = ds[(1, 0, 5)], ds[(1, 0, 5)]
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert a["l1"].shape == (3, 64, 128) and a["d1"].shape == (1, 64, 128) and a["valid_flow"].dtype == torch.bool


def test_resume_after_a_stop_gives_identical_weights(tmp_path):
    cfg = LoopConfig(seed=3, workers=0, ckpt_every=0)
    m1 = _model()
    r = train(m1, STAGES, _ds, tmp_path / "a", cfg)
    assert r["finished"]
    for stop in (2, 4):  # inside stage 0, then inside stage 1
        m2 = _model()
        run = tmp_path / f"b{stop}"
        assert not train(m2, STAGES, _ds, run, LoopConfig(seed=3, workers=0, ckpt_every=0, stop_at=stop))["finished"]
        m3 = _model()  # a fresh process: new model, state from disk
        assert train(m3, STAGES, _ds, run, cfg, resume=True)["finished"]
        for (k, p), q in zip(m1.state_dict().items(), m3.state_dict().values(), strict=True):
            assert torch.equal(p, q), k
    assert not torch.equal(m1.state_dict()["encoder.convs.0.0.weight"] if "encoder.convs.0.0.weight" in
                           m1.state_dict() else next(iter(m1.state_dict().values())),
                           next(iter(_model().state_dict().values())))


@pytest.mark.parametrize("warmup", [False, True])
def test_ema_stage_ends_at_the_moving_average_of_its_weights(tmp_path, warmup):
    """ema = d: the stage's result is ē_k = d_k·ē_(k−1) + (1 − d_k)·w_k over its steps, seeded with the start
    weights, with d_k = d, or min(d, (1 + k) / (10 + k)) under warmup (0.18, 0.25, 0.31 here); the plain weights
    w_k come from runs of the same batches without the average, stopped after k steps."""
    one = build_schedule("px", "smoke", ScheduleConfig(steps=3, batch=2, crop=(128, 64), pad_to=(128, 64),
                                                       lr0=1e-3))
    d = 0.6
    ws = [_model().state_dict()]
    for k in (1, 2, 3):
        m = _model()
        train(m, one, _ds, tmp_path / f"plain{k}", LoopConfig(seed=3, workers=0, ckpt_every=0, stop_at=k))
        ws.append(m.state_dict())
    expect = {n: t.clone() for n, t in ws[0].items()}
    for k, w in enumerate(ws[1:], start=1):
        dk = min(d, (1 + k) / (10 + k)) if warmup else d
        expect = {n: dk * expect[n] + (1 - dk) * w[n] for n in expect}
    avg = build_schedule("px", "smoke", ScheduleConfig(steps=3, batch=2, crop=(128, 64), pad_to=(128, 64),
                                                       lr0=1e-3, ema=d, ema_warmup=warmup))
    m = _model()
    seen = []
    hooks = Hooks(validate=lambda model, si, step: seen.append({n: t.clone() for n, t in model.state_dict().items()})
                  or {})
    train(m, avg, _ds, tmp_path / "ema", LoopConfig(seed=3, workers=0, ckpt_every=0), hooks)
    name = "encoder.convs.0.0.weight" if "encoder.convs.0.0.weight" in expect else next(iter(expect))
    assert not torch.allclose(expect[name], ws[3][name])  # the average is not the last weights
    for n, t in m.state_dict().items():
        assert torch.allclose(t, expect[n], atol=1e-6), n
    assert all(torch.allclose(seen[-1][n], expect[n], atol=1e-6) for n in expect)  # validation saw the average


@pytest.mark.parametrize("warmup", [False, True])
def test_resume_with_ema_gives_identical_weights(tmp_path, warmup):
    stages = build_schedule("px-then-gt", "smoke", ScheduleConfig(steps=3, gt_steps=2, batch=2, crop=(128, 64),
                                                                  pad_to=(128, 64), ema=0.8, ema_warmup=warmup))
    cfg = LoopConfig(seed=3, workers=0, ckpt_every=0)
    m1 = _model()
    train(m1, stages, _ds, tmp_path / "a", cfg)
    for stop in (2, 4):  # inside stage 0, then inside stage 1
        run = tmp_path / f"b{stop}"
        assert not train(_model(), stages, _ds, run, LoopConfig(seed=3, workers=0, ckpt_every=0, stop_at=stop))[
            "finished"]
        m3 = _model()
        assert train(m3, stages, _ds, run, cfg, resume=True)["finished"]
        for (k, p), q in zip(m1.state_dict().items(), m3.state_dict().values(), strict=True):
            assert torch.equal(p, q), k


def test_ema_out_of_range_is_refused():
    from distill.labels.errors import ConfigError

    with pytest.raises(ConfigError, match="ema must be in"):
        build_schedule("gt", "smoke", ScheduleConfig(ema=1.0))


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_sanity_tiny_model_learns(tmp_path, precision):
    """The tiny DWARF on warped textures: D1 validation EPE falls, in fp32 and under bf16 autocast (what
    ``precision = "auto"`` trains in on a CPU with AMX)."""
    from tests.conftest import FULL

    torch.set_num_threads(1)
    steps = 300 if FULL else 16
    stages = build_schedule("gt", "smoke", ScheduleConfig(steps=steps, batch=2, crop=(128, 64), pad_to=(128, 64),
                                                           lr0=2e-3))
    src = WarpedTexture(16, seed=0)
    val = WarpedTexture(4, seed=99)

    def epe(model):
        model.eval()
        errs = []
        with torch.no_grad():
            for i in range(len(val)):
                imgs, lab = val.load(i)
                t = [torch.from_numpy(imgs[k]).permute(2, 0, 1)[None].float() / 255 for k in ("l1", "r1", "l2", "r2")]
                out = model.predict(*t)
                c = (slice(8, -8), slice(16, -16))  # away from the reflect-padded borders of the warps
                fl = np.linalg.norm(out["flow"][0].permute(1, 2, 0).numpy() - lab.flow, axis=-1)
                errs.append([float(np.abs(out["d1"][0, 0].numpy() - lab.d1)[c].mean()), float(fl[c].mean())])
        return np.mean(errs, axis=0)

    model = _model()
    before = epe(model)
    train(model, stages, lambda si, st: TrainDataset(src, st.augment, 0, si), tmp_path,
          LoopConfig(workers=0, ckpt_every=0, precision=precision))
    assert all(p.dtype == torch.float32 for p in model.parameters())  # autocast leaves the weights fp32
    after = epe(model)
    print("EPE before", before, "after", after)
    # short form (16 steps, measured 3.56 -> 0.84 px): D1 only. Not a bug: D1 ~ U(2, 6) is learnt as its mean first
    # (the best constant has EPE 1.0 px, from 4 px at zero), while the flow (u, v) ~ U(±3) × U(±2) is mean-zero, so
    # zero is already the best constant and only real matching lowers it. tests/training/test_sanity_synth.py shows
    # flow learning (Fl EPE −29 % in 60 steps) on distill.synth scenes; flow here needs the long form (DISTILL_FULL=1)
    assert after[0] < 0.5 * before[0]
    if FULL:
        assert after[1] < 0.7 * before[1]


def test_bf16_runs_the_forward_in_bf16_and_the_loss_in_fp32():
    """forward_loss under bf16: the loss is near fp32's but not equal (autocast took effect), its gradient points
    the same way, and the predictions the loss saw are fp32."""
    from distill.training.loop import forward_loss
    from distill.training.losses import LossConfig

    model = _model().train()
    imgs, lab = WarpedTexture(2, seed=5).load(0)
    b = {k: torch.from_numpy(imgs[k]).permute(2, 0, 1)[None].float() / 255 for k in ("l1", "r1", "l2", "r2")}
    b.update(d1=torch.from_numpy(lab.d1)[None, None], d2=torch.from_numpy(lab.d2)[None, None],
             flow=torch.from_numpy(lab.flow).permute(2, 0, 1)[None])
    b.update({f"valid_{k}": torch.ones_like(b["d1"], dtype=torch.bool) for k in ("d1", "d2", "flow")})
    out = {}
    for precision in ("fp32", "bf16"):
        model.zero_grad(set_to_none=True)
        loss, logs, preds = forward_loss(model, model, b, LossConfig("kitti"), precision)
        loss.backward()
        out[precision] = (logs["data"], torch.cat([p.grad.flatten() for p in model.parameters()]), preds)
    (l32, g32, _), (l16, g16, p16) = out["fp32"], out["bf16"]
    assert 0 < abs(l16 - l32) / l32 < 2e-2
    assert float(torch.nn.functional.cosine_similarity(g32, g16, dim=0)) > 0.98
    assert all(p.dtype == torch.float32 for p in p16)


@pytest.mark.parametrize(("loop", "expect"), [
    ({"val_every": 3}, [(0, 3), (0, 6), (1, 2)]),  # one interval over the run: the short stage only at its end
    ({"val_every": 3, "stage_val_points": 2}, [(0, 3), (0, 6), (1, 1), (1, 2)]),  # two in each stage, its end one
])
def test_validations_per_stage(tmp_path, loop, expect):
    stages = build_schedule("px-then-gt", "smoke", ScheduleConfig(steps=6, gt_steps=2, batch=2, crop=(128, 64),
                                                                  pad_to=(128, 64)))
    seen = []
    hooks = Hooks(validate=lambda model, si, step: seen.append((si, step)) or {})
    train(_model(), stages, _ds, tmp_path, LoopConfig(seed=3, workers=0, ckpt_every=0, **loop), hooks)
    assert seen == expect
