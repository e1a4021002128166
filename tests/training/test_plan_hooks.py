"""The plan hooks of experiments (distill.training.plan.with_label_transform, with_items, without_halvings and the
StoreSource transform they reach): each changes what it says and leaves the request, so the run's key and
RUN/config.toml, as they were."""

from __future__ import annotations

import pickle
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from distill.labels.errors import ConfigError
from distill.labels.schema import Labels
from distill.training.config_file import resolved_config
from distill.training.data import StoreItem, StoreSource
from distill.training.lr import lr_at
from distill.training.plan import Plan, TrainRequest, with_items, with_label_transform, without_halvings
from distill.training.stages import ScheduleConfig, build_schedule

ITEMS = (StoreItem("proxy", "kitti15/multiview/000000_09"), StoreItem("proxy", "kitti15/multiview/000000_10"),
         StoreItem("gt", "kitti15/training/000000_10"))


def _plan(tmp_path: Path, schedule: str = "px-then-gt", **train) -> Plan:
    req = TrainRequest(schedule=schedule, out=tmp_path / "run", preset="ablation",
                       train=ScheduleConfig(steps=80, gt_steps=20, lr0=1e-3, **train))
    stages = build_schedule(req.schedule, req.preset, req.train)
    return Plan(req, stages, tuple(ITEMS for _ in stages), (0,), (1,), "validation on sequence 1")


def _labels(value: float) -> Labels:
    z = np.full((2, 3), value, np.float32)
    return Labels(d1=z, d2=z.copy(), flow=np.zeros((2, 3, 2), np.float32), valid={c: z > -1 for c in ("d1", "d2",
                                                                                                    "flow")})


def _add(amount: float, item: StoreItem, labels: Labels) -> Labels:
    return replace(labels, d1=labels.d1 + amount)


def _double(item: StoreItem, labels: Labels) -> Labels:
    return replace(labels, d1=labels.d1 * 2)


class _ShardStore:
    """A LabelStore stand-in whose every row has its images in the shard."""

    def read_sample(self, sid, confidence=False, extras=False):
        return _labels(1.0), {k: np.zeros((2, 3, 3), np.uint8) for k in ("l1", "r1", "l2", "r2")}


def test_store_source_applies_its_transform_to_every_row_it_loads():
    from functools import partial

    src = StoreSource({"proxy": _ShardStore(), "gt": _ShardStore()}, ITEMS, images="shard",
                      transform=partial(_add, 2.0))
    _, labels = src.load(0)
    np.testing.assert_array_equal(labels.d1, 3.0)
    np.testing.assert_array_equal(labels.d2, 1.0)  # only what the transform changed
    _, plain = StoreSource({"proxy": _ShardStore()}, ITEMS[:1], images="shard").load(0)
    np.testing.assert_array_equal(plain.d1, 1.0)


def test_label_transforms_chain_in_their_order_reach_the_datasets_and_pickle(tmp_path):
    from functools import partial

    from distill.training.run import _datasets

    plan = _plan(tmp_path)
    assert plan.label_transform is None
    edited = with_label_transform(with_label_transform(plan, partial(_add, 1.0)), _double)
    out = edited.label_transform(ITEMS[0], _labels(1.0))
    np.testing.assert_array_equal(out.d1, 4.0)  # (1 + 1) · 2: the first transform first
    again = pickle.loads(pickle.dumps(edited.label_transform))  # loader workers that do not fork receive it
    np.testing.assert_array_equal(again(ITEMS[0], _labels(1.0)).d1, 4.0)
    ds = _datasets(replace(edited, stores={"proxy": _ShardStore(), "gt": _ShardStore()}))(0, edited.stages[0])
    assert ds.source.transform is edited.label_transform
    assert edited.request == plan.request and resolved_config(edited) == resolved_config(plan)


def test_with_items_keeps_what_it_is_told_and_refuses_an_empty_stage(tmp_path):
    plan = _plan(tmp_path)
    kept = with_items(plan, lambda i: i.store != "proxy" or i.sample_id.endswith("_10"))
    assert kept.items == (ITEMS[1:], ITEMS[1:])
    assert kept.stages == plan.stages and kept.request == plan.request
    with pytest.raises(ConfigError, match="stage px: no rows left"):
        with_items(plan, lambda i: False)


@pytest.mark.parametrize("stage2_lr", ["continue", "restart", "own"])
def test_without_halvings_keeps_lr0_for_every_step_and_the_config(tmp_path, stage2_lr):
    plan = _plan(tmp_path, stage2_lr=stage2_lr)
    flat = without_halvings(plan)
    assert [st.lr.boundaries for st in plan.stages][0] != ()  # the plan had halvings
    for st in flat.stages:
        assert st.lr.boundaries == () and lr_at(st.lr, 0) == 1e-3
    assert [replace(st, lr=None) for st in flat.stages] == [replace(st, lr=None) for st in plan.stages]
    assert flat.request == plan.request and resolved_config(flat) == resolved_config(plan)
    # what [train] halvings = [] gives, had it been asked for
    asked = build_schedule("px-then-gt", "ablation", replace(plan.request.train, halvings=()))
    assert [st.lr for st in flat.stages] == [st.lr for st in asked]


def test_without_halvings_scales_lr0_by_a_factor_stage2_lr(tmp_path):
    (_, gt) = without_halvings(_plan(tmp_path, stage2_lr=0.5)).stages
    assert gt.lr.boundaries == () and lr_at(gt.lr, 0) == pytest.approx(5e-4)
