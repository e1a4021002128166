"""`distill reproduce table2`: the paper's Table 2 (Gt, Px, Px+Gt, Px→Gt) and two rows beyond it.

    from distill.reproduce import Table2Request, reproduce_table2
    results = reproduce_table2(Table2Request(preset="smoke", out=Path("out")))

Modules: presets (the recipe schema; the shipped recipes smoke / cpu / paper are distill/recipes/table2/*.toml),
teacher (the OpenCV teacher with its consistency checks kept as extras), prepare (synthetic trees, labels,
pre-training), cells (one schedule × seed run), table (paper constants, aggregation, markdown), chart (bar-chart
PNG), run (the orchestration), demo (`distill demo`: the main job end to end on the embedded synthetic data).
"""

from distill.reproduce.presets import ReproPreset, get_preset
from distill.reproduce.run import Table2Request, reproduce_table2

__all__ = ["ReproPreset", "Table2Request", "get_preset", "reproduce_table2"]
