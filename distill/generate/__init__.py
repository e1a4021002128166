"""Proxy-label generation: plan, dask engine, shard tasks, resume (docs/design.md, Data flow)."""

from distill.generate.plan import GenerateConfig
from distill.generate.run import GenerateResult, generate

__all__ = ["GenerateConfig", "GenerateResult", "generate"]
