"""Learning-rate schedules as data: piecewise-constant, pure functions of the optimiser step.

The official code (docs/training.md) uses TF ``piecewise_constant`` with values lr0/2^i: the value
for the update at 0-based step ``s`` is ``values[i]`` where ``i`` = number of boundaries b with s > b
(TF compares ``global_step > boundary``; the update at step b still uses the old value).
"""

from __future__ import annotations

from dataclasses import dataclass

from distill.labels.errors import ConfigError


@dataclass(frozen=True)
class LRSchedule:
    """Piecewise-constant learning rate: ``values[i]`` after ``boundaries[i-1]`` (steps, 0-based)."""

    boundaries: tuple[int, ...]
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.values) != len(self.boundaries) + 1:
            raise ConfigError(f"lr schedule needs {len(self.boundaries) + 1} values for {len(self.boundaries)} "
                              f"boundaries, got {len(self.values)}")
        if list(self.boundaries) != sorted(self.boundaries):
            raise ConfigError(f"lr boundaries must increase: {self.boundaries}")
        if any(v <= 0 for v in self.values):
            raise ConfigError(f"learning rates must be > 0: {self.values}")


def halvings(lr0: float, boundaries: tuple[int, ...] | list[int]) -> LRSchedule:
    """lr0 halved at every boundary: the official optimiser (values lr0/2^i)."""
    b = tuple(int(x) for x in boundaries)
    return LRSchedule(b, tuple(lr0 / 2**i for i in range(len(b) + 1)))


def lr_at(schedule: LRSchedule, step: int) -> float:
    """Learning rate of the update at 0-based ``step``."""
    i = sum(1 for b in schedule.boundaries if step > b)
    return schedule.values[i]


def shifted(schedule: LRSchedule, offset: int) -> LRSchedule:
    """The same schedule seen from a step counter that starts ``offset`` steps later.

    ``lr_at(shifted(s, k), t) == lr_at(s, t + k)`` for every t ≥ 0: a second stage that *continues*
    a global schedule instead of restarting it (``retrain: true`` would restart it).
    """
    keep = [(b - offset, i) for i, b in enumerate(schedule.boundaries) if b - offset >= 0]
    first = sum(1 for b in schedule.boundaries if b - offset < 0)
    values = (schedule.values[first],) + tuple(schedule.values[i + 1] for _, i in keep)
    return LRSchedule(tuple(b for b, _ in keep), values)


def scaled(schedule: LRSchedule, factor: float) -> LRSchedule:
    return LRSchedule(schedule.boundaries, tuple(v * factor for v in schedule.values))


def change_points(schedule: LRSchedule, steps: int) -> list[tuple[int, float]]:
    """(first step, lr) for every constant piece that starts before ``steps``: for --dry-run."""
    out = [(0, lr_at(schedule, 0))]
    for b in schedule.boundaries:
        if b + 1 < steps:
            out.append((b + 1, lr_at(schedule, b + 1)))
    return out
