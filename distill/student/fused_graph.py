"""The graph of one fused level (fused.py): the convs that read concatenations (consumers) and the tensors the
concatenations are made of (sources), with the slice of each consumer's input channels that each source is.

An Estimator's backbone layer j reads cat(x, b1..b_{j-1}); layer j of head n reads cat(x, b1..bm, n1..n_{j-1});
head n's prediction conv (and, at level 2, the first conv of its context net) reads ζ_n = cat(x, b1..bm, n1..nk).
Without dense connections each reads its predecessor only. A conv is linear in its input channels, so it is the
sum over its sources of a conv of the source by the matching weight slice, the bias added once (with the first
source); ``Source.weights`` stacks the slices of all the consumers of one source, so one conv per source computes
every share of it.

Consumers are numbered in *block order*: the backbone layers, then per head its layers, its prediction conv and
its context conv. ``Consumer.channels`` are its output channels in that order: side by side, the pre-activations of
all consumers make one B×``LevelGraph.channels``×h×w block.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn

from distill.student.estimator import HEADS

NAMES = tuple(name for name, _ in HEADS)


@dataclass(eq=False)
class Consumer:
    """A 3×3 conv reading a concatenation of sources: ``name`` ("backbone.0", "d1.1", "d1.pred", "d1.context"),
    ``conv`` the Estimator's (or ContextNet's) own nn.Conv2d, ``index`` its place in block order and ``channels``
    its output channels in the block."""

    name: str
    conv: nn.Conv2d
    index: int
    channels: slice


@dataclass(frozen=True, eq=False)
class Read:
    """A source read by a consumer: its channels are input channels [offset, offset + width) of consumer.conv;
    ``bias``: its share carries the conv's bias (the source comes first in the consumer's concatenation)."""

    consumer: Consumer
    offset: int
    width: int
    bias: bool


@dataclass(eq=False)
class Source:
    """A B×width×h×w tensor the level's consumers read: the level input ``x``, a backbone layer's output
    ("backbone.j") or a head layer's output ("d1.j"). ``producer``: the consumer whose activated output it is
    (None for x); ``reads``: its consumers, in block order."""

    name: str
    width: int
    producer: Consumer | None
    reads: tuple[Read, ...] = ()

    @property
    def splits(self) -> list[int]:
        """The output channels of each read's share, in the order of ``reads``."""
        return [r.consumer.conv.out_channels for r in self.reads]

    @property
    def block(self) -> slice:
        """The block channels of its consumers (one contiguous run when ``LevelGraph.blockwise``)."""
        return slice(self.reads[0].consumer.channels.start, self.reads[-1].consumer.channels.stop)

    def params(self) -> list[nn.Parameter]:
        """The parameters ``weights`` reads (of each consumer's conv, as they are now)."""
        return [p for r in self.reads for p in (r.consumer.conv.weight, r.consumer.conv.bias)]

    def weights(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(weight Σcout×width×3×3, bias Σcout): each consumer's weight slice of this source, stacked in the order of
        ``reads``; the bias of the consumers whose bias this source carries, zeros for the others."""
        convs = [(r, r.consumer.conv) for r in self.reads]
        weight = torch.cat([c.weight[:, r.offset : r.offset + r.width] for r, c in convs], 0)
        bias = torch.cat([c.bias if r.bias else c.bias.new_zeros(c.out_channels) for r, c in convs])
        return weight, bias


@dataclass(eq=False)
class LevelGraph:
    """The sources and consumers of one level.

    input: the Source ``x``; backbone: the backbone layers' outputs; heads: head name -> its layers' outputs;
    zetas: head name -> the sources of ζ in its channel order; preds / contexts: head name -> its prediction conv /
    its context net's first conv (empty without context nets); consumers: all of them in block order; channels:
    the width of the block; blockwise: every consumer reads x and every source's consumers are one contiguous run
    of block order (dense connections), so the shares can be summed in the block itself.
    """

    input: Source
    backbone: list[Source] = field(default_factory=list)
    heads: dict[str, list[Source]] = field(default_factory=dict)
    zetas: dict[str, list[Source]] = field(default_factory=dict)
    preds: dict[str, Consumer] = field(default_factory=dict)
    contexts: dict[str, Consumer] = field(default_factory=dict)
    consumers: list[Consumer] = field(default_factory=list)
    channels: int = 0
    blockwise: bool = False

    @property
    def sources(self) -> list[Source]:
        """x, the backbone outputs, then each head's outputs: an order in which every producer's sources come
        before it."""
        return [self.input, *self.backbone, *(s for n in NAMES for s in self.heads[n])]


def conv_of(layer: nn.Module) -> nn.Conv2d:
    """The conv of an estimator layer (a conv, or a conv followed by its activation)."""
    return layer[0] if isinstance(layer, nn.Sequential) else layer


def level_graph(est: nn.Module, contexts: dict[str, nn.Conv2d] | None = None) -> LevelGraph:
    """The graph of Estimator ``est`` and, with ``contexts`` (head name -> first conv of its context net), of
    those convs on each head's ζ."""
    dense = est.backbone.dense
    read_lists: list[tuple[Consumer, list[Source]]] = []

    def consumer(name: str, conv: nn.Conv2d, srcs: list[Source]) -> Consumer:
        c = Consumer(name, conv, len(read_lists), slice(0, 0))
        read_lists.append((c, srcs if dense else srcs[-1:]))
        return c

    def layers(prefix: str, stack: nn.Module, srcs: list[Source]) -> tuple[list[Source], list[Source]]:
        made = []
        for j, layer in enumerate(stack.layers):
            c = consumer(f"{prefix}.{j}", conv_of(layer), srcs)
            made.append(Source(c.name, c.conv.out_channels, c))
            srcs = [*srcs, made[-1]] if dense else made[-1:]
        return made, srcs

    x = Source("x", conv_of(est.backbone.layers[0]).in_channels, None)
    g = LevelGraph(x)
    g.backbone, features = layers("backbone", est.backbone, [x])
    for n in NAMES:
        g.heads[n], g.zetas[n] = layers(n, est.heads[n], features)
        g.preds[n] = consumer(f"{n}.pred", est.preds[n], g.zetas[n])
        if contexts is not None:
            g.contexts[n] = consumer(f"{n}.context", contexts[n], g.zetas[n])
    reads: dict[str, list[Read]] = {s.name: [] for s in g.sources}
    for c, srcs in read_lists:
        c.channels = slice(g.channels, g.channels + c.conv.out_channels)
        g.channels += c.conv.out_channels
        offset = 0
        for i, s in enumerate(srcs):
            reads[s.name].append(Read(c, offset, s.width, i == 0))
            offset += s.width
    for s in g.sources:
        s.reads = tuple(reads[s.name])
    g.consumers = [c for c, _ in read_lists]
    g.blockwise = len(x.reads) == len(g.consumers) and all(
        [r.consumer.index for r in s.reads] == list(range(s.reads[0].consumer.index, s.reads[-1].consumer.index + 1))
        for s in g.sources if s.reads)
    return g
