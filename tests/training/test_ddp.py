"""DistributedDataParallel on CPU: 2 gloo processes (torch.multiprocessing spawn) train 2 steps of the tiny variant.

Each rank takes its slice of the global batch (distill.training.data.StepSampler), DDP averages the gradients, so both
ranks must end with identical weights, moved from the initial ones and equal (to float rounding) to a one-process
run whose batch is the global batch.
"""

from __future__ import annotations

import os

import torch
import torch.multiprocessing as mp

from distill.machine import free_port
from distill.training.stages import ScheduleConfig, build_schedule

STEPS, BATCH = 2, 1
STAGES = build_schedule("gt", "smoke", ScheduleConfig(steps=STEPS, batch=BATCH, crop=(128, 64), pad_to=(128, 64),
                                                      lr0=1e-3))


def _model():
    from distill.student import build_student

    torch.manual_seed(0)
    # the official formulation: Adam's first steps move each weight by about ±lr whatever its gradient's size, so a
    # gradient near 0 flips with float rounding; with unit features (the tiny default) one weight here ends 7.8 %
    # of a step away from the one-process run, which compares rounding rather than the gradient averaging
    return build_student("tiny", init="xavier", cosine=False)


def _fit(run_dir, stages) -> dict:
    from distill.training.data import TrainDataset
    from distill.training.loop import LoopConfig, train
    from tests.training._fake import WarpedTexture

    model = _model()
    out = train(model, stages, lambda si, st: TrainDataset(WarpedTexture(6, seed=si), st.augment, 3, si), run_dir,
                LoopConfig(seed=3, workers=0, ckpt_every=0))
    assert out["finished"]
    return model.state_dict()


def _worker(rank: int, world: int, port: int, out_dir: str) -> None:
    # the environment torchrun sets; distill.training.run joins the group from it exactly as under torchrun
    os.environ.update(RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE=str(world), MASTER_ADDR="127.0.0.1",
                      MASTER_PORT=str(port))
    torch.set_num_threads(1)
    import torch.distributed as dist

    from distill.training.run import _init_distributed

    device, got = _init_distributed("cpu")
    assert (device, got) == ("cpu", rank)
    try:
        state = _fit(os.path.join(out_dir, "run"), STAGES)
        torch.save(state, os.path.join(out_dir, f"rank{rank}.pt"))
    finally:
        dist.destroy_process_group()


def test_two_gloo_ranks_end_identical_and_match_the_global_batch(tmp_path):
    port = free_port()
    mp.spawn(_worker, args=(2, port, str(tmp_path)), nprocs=2, join=True)
    r0 = torch.load(tmp_path / "rank0.pt", weights_only=True)
    r1 = torch.load(tmp_path / "rank1.pt", weights_only=True)
    init = _model().state_dict()
    assert r0.keys() == r1.keys() == init.keys()
    for k in r0:
        assert torch.equal(r0[k], r1[k]), k  # DDP keeps the replicas bit-identical
    moved = [k for k in r0 if r0[k].is_floating_point() and not torch.equal(r0[k], init[k])]
    assert len(moved) > 0.9 * sum(1 for v in init.values() if v.is_floating_point())
    assert (tmp_path / "run" / "state.pt").exists()  # rank 0 wrote the state
    # one process, batch = the global batch (2 × 1): the same samples, the same averaged gradient
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        single = _fit(tmp_path / "single", build_schedule("gt", "smoke", ScheduleConfig(
            steps=STEPS, batch=2 * BATCH, crop=(128, 64), pad_to=(128, 64), lr0=1e-3)))
    finally:
        torch.set_num_threads(threads)
    worst = max(float((r0[k].float() - single[k].float()).abs().max()) for k in moved)
    step = max(float((r0[k].float() - init[k].float()).abs().max()) for k in moved)
    assert worst < 0.05 * step, (worst, step)
