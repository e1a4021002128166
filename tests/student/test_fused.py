"""The fused backend's levels (distill/student/fused.py): their graph of sources and consumers, parameters that stay
the estimators' own, and the stacked-weight cache following every change of the weights."""

from __future__ import annotations

import copy

import torch

from distill.student import build_student
from distill.student.fused_graph import NAMES


def _inputs(shape=(1, 3, 64, 128)):
    g = torch.Generator().manual_seed(1)
    return [torch.rand(*shape, generator=g) for _ in range(4)]


def test_each_consumer_reads_its_whole_input_once_from_its_sources():
    m = build_student("tiny")
    assert sorted(m.fused_levels) == ["2", "3", "4", "5", "6"]
    g = m.fused_levels["2"].graph
    assert [s.name for s in g.sources] == ["x", "backbone.0", "backbone.1", "backbone.2",
                                           *(f"{n}.{j}" for n in NAMES for j in range(2))]
    assert [c.name for c in g.consumers][-4:] == ["flow.0", "flow.1", "flow.pred", "flow.context"]
    assert g.blockwise and len(g.input.reads) == len(g.consumers)  # dense: x feeds every conv
    for c in g.consumers:  # the sources' slices tile the conv's input channels, the bias with the first
        reads = sorted((r for s in g.sources for r in s.reads if r.consumer is c), key=lambda r: r.offset)
        assert [r.offset for r in reads] == [sum(r.width for r in reads[:i]) for i in range(len(reads))]
        assert sum(r.width for r in reads) == c.conv.in_channels and [r.bias for r in reads].count(True) == 1
    assert g.channels == sum(c.conv.out_channels for c in g.consumers)
    baseline = build_student("baseline").fused_levels["3"].graph
    # no dense connections: each layer reads its predecessor, the backbone's last layer feeds the three heads
    assert not baseline.blockwise and [len(s.reads) for s in baseline.sources] == [1, 1, 1, 3, 1, 1, 1, 1, 1, 1]


def test_fused_levels_hold_no_parameters_of_their_own():
    m = build_student("tiny")
    own = {id(p) for p in m.parameters()}
    assert all(id(p) in own for level in m.fused_levels.values() for p in level.parameters())
    assert not any("fused" in k for k in m.state_dict())
    ema = copy.deepcopy(m)  # AveragedModel's copy: the copy's levels evaluate the copy's estimators
    assert ema.fused_levels["4"].est is ema.estimators["4"] and ema.fused_levels["2"].context is ema.refiners


def test_the_stacked_weight_cache_follows_conversions_and_replaced_parameters():
    torch.manual_seed(0)
    m, ref = build_student("tiny").eval(), build_student("tiny").eval()
    ref.backend = "reference"
    imgs = _inputs()

    def agree():
        ref.load_state_dict(m.state_dict())
        with torch.inference_mode():
            torch.testing.assert_close(m(*imgs)[0], ref(*imgs)[0], rtol=1e-4, atol=1e-5)

    agree()  # fills the cache
    m.half().float()  # rounds the weights without bumping their versions: the conversion clears the cache
    agree()
    sd = {k: v * 0.5 for k, v in m.state_dict().items()}
    m.load_state_dict(sd, assign=True)  # new Parameter objects
    agree()
    m.fused_levels["2"].cache.clear()
    agree()
