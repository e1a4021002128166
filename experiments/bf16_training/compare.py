"""A Table 2 run trained in bf16 against the committed fp32 run of the same recipe, row by row and metric by metric.

    python experiments/bf16_training/compare.py docs/results/table2_cpu/results.json \
        experiments/bf16_training/results/table2_cpu_bf16_seed0.json > experiments/bf16_training/results/compare.json

Per (row, metric): the fp32 seeds' mean, sample std and seed-0 value, the bf16 run's mean, its difference from
the fp32 mean in units of the fp32 std (``z``) and from the fp32 seed 0 (the same seed, so the same data order
and augmentation: the difference is the arithmetic's). ``within`` is |z| <= 2.
"""

from __future__ import annotations

import json
import sys

METRICS = ("F1-All", "D1-All", "D2-All", "SF-All")


def main() -> None:
    fp32, bf16 = (json.load(open(p)) for p in sys.argv[1:3])
    ref = {r["label"]: r for r in fp32["rows"] if "stats" in r}
    rows = {}
    for r in bf16["rows"]:
        if "stats" not in r or r["label"] not in ref:
            continue
        for m in METRICS:
            a, b = ref[r["label"]]["stats"][m], r["stats"][m]
            z = (b["mean"] - a["mean"]) / a["std"] if a["std"] else None
            rows[f"{r['label']} {m}"] = {
                "row": r["label"], "metric": m, "fp32_mean": round(a["mean"], 3), "fp32_std": round(a["std"], 3),
                "fp32_seed0": round(a["seeds"][0], 3), "bf16": round(b["mean"], 3),
                "bf16_minus_seed0": round(b["mean"] - a["seeds"][0], 3), "z": round(z, 2) if z is not None else None,
                "within": z is not None and abs(z) <= 2}
    print(json.dumps({"fp32": {"file": sys.argv[1], "precisions": fp32.get("precisions"), "seeds": fp32["seeds"],
                               "machine": fp32["machine"]["cpu_model"]},
                      "bf16": {"file": sys.argv[2], "precisions": bf16.get("precisions"), "seeds": bf16["seeds"],
                               "machine": bf16["machine"]["cpu_model"],
                               "cpu_features": bf16["machine"].get("cpu_features")},
                      "rows": rows, "within": sum(v["within"] for v in rows.values()), "of": len(rows)}, indent=1))


if __name__ == "__main__":
    main()
