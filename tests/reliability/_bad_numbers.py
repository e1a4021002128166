"""Bad numbers for every command's int/float options, config keys and recipe keys: nan, ±inf, past a field's
range (distill.checks.ranged), past a typer min/max, past the machine's memory. test_bad_inputs_cli turns each
row into a Case: the command must exit 2 with one ``error:`` line naming the option or key as written, and
write nothing.

``NUMBER_CASES`` rows are (case id, command, extra argv, strings the error line must hold); the command is one of
test_bad_inputs_cli's argv builders. ``NUMBER_CONFIGS`` are [run]/[train]/[loop] TOML snippets for
``train --config`` with the key the error names.
"""

from __future__ import annotations

NUMBER_CASES = [
    # distill synth OUT: SynthConfig's ranges, named by the options
    ("synth/--noise/nan", "synth", ("--noise", "nan"), ("--noise", "nan")),
    ("synth/--noise/huge", "synth", ("--noise", "1e9"), ("--noise", "[0, 64]")),
    ("synth/--noise/inf", "synth", ("--noise", "inf"), ("--noise", "inf")),
    ("synth/--illumination/nan", "synth", ("--illumination", "nan"), ("--illumination", "nan")),
    ("synth/--illumination/above-0.5", "synth", ("--illumination", "0.6"), ("--illumination", "[0, 0.5]")),
    ("synth/--seed/negative", "synth", ("--seed", "-1"), ("--seed", "-1")),
    ("synth/--seed/huge", "synth", ("--seed", str(2**40)), ("--seed", str(2**40))),
    ("synth/--width/huge", "synth", ("--width", "100000"), ("--width", "[64, 8192]")),
    ("synth/--height/huge", "synth", ("--height", "100000"), ("--height", "[32, 4096]")),
    ("synth/--frames/huge", "synth", ("--frames", "100000"), ("--frames", "[12, 99]")),
    ("synth/--seed/past-any-float", "synth", ("--seed", "9" * 400), ("--seed",)),
    ("synth/--num-sequences/huge", "synth", ("--num-sequences", "10000000"), ("--num-sequences", "999999")),
    # distill generate: GenerateConfig's ranges
    ("generate/--batch-size/huge", "generate", ("--batch-size", "1000000000"), ("--batch-size", "[1, 256]")),
    ("generate/--batch-size/float-notation", "generate", ("--batch-size", "1e9"), ("--batch-size",)),
    ("generate/--shard-size/huge", "generate", ("--shard-size", "1000000"), ("--shard-size", "[1, 100000]")),
    ("generate/--workers/huge", "generate", ("--workers", "100000"), ("--workers", "[0, 256]")),
    # distill train: --set over ScheduleConfig / LoopConfig, the options over LoopConfig's ranges
    ("train/--set/lr0-huge", "train", ("--set", "train.lr0=1e300"), ("--set", "[train] lr0", "(0, 1]")),
    ("train/--set/lr0-nan", "train", ("--set", "train.lr0=nan"), ("--set", "[train] lr0", "nan")),
    ("train/--set/lr0-inf", "train", ("--set", "train.lr0=inf"), ("--set", "[train] lr0")),
    ("train/--set/batch-huge", "train", ("--set", "train.batch=1000000000"), ("--set", "[train] batch", "4096")),
    ("train/--set/batch-past-memory", "train", ("--set", "train.batch=4096", "--set", "train.crop=[16384, 16384]"),
     ("--set", "[train] batch", "memory")),
    ("train/--set/steps-huge", "train", ("--set", "train.steps=1000000000000"), ("--set", "[train] steps")),
    ("train/--set/ema-nan", "train", ("--set", "train.ema=nan"), ("--set", "[train] ema")),
    ("train/--set/halvings-inf", "train", ("--set", "train.halvings=[inf]"), ("--set", "[train] halvings")),
    ("train/--set/workers-huge", "train", ("--set", "loop.workers=1000000"), ("--set", "[loop] workers")),
    ("train/--set/variant-unknown", "train", ("--set", "run.variant=huge"), ("--set", "[run] variant", "huge")),
    ("train/--seed/huge", "train", ("--seed", str(2**40)), ("--seed", str(2**40))),
    ("train/--workers/huge", "train", ("--workers", "1000000"), ("--workers", "[0, 256]")),
    # distill reproduce: the recipe's ranges (ReproPreset, TrainKnobs, Pretrain, SynthConfig), by option or key
    ("reproduce/--seeds/huge", "table2", ("--seeds", "1000000"), ("--seeds", "[1, 100]")),
    ("reproduce/--threads/huge", "table2", ("--threads", "1000000"), ("--threads", "[0, 1024]")),
    ("reproduce/--set/lr0-huge", "table2", ("--set", "train.lr0=1e300"), ("--set", "train.lr0", "(0, 1]")),
    ("reproduce/--set/lr0-nan", "table2", ("--set", "train.lr0=nan"), ("--set", "train.lr0", "finite")),
    ("reproduce/--set/seeds-zero", "table2", ("--set", "seeds=0"), ("--set", "seeds", "[1, 100]")),
    ("reproduce/--set/batch-huge", "table2", ("--set", "train.batch=1000000000"), ("--set", "train.batch")),
    ("reproduce/--set/batch-past-memory", "table2", ("--set", "train.batch=4096", "--set", "train.crop=[16384, 16384]"),
     ("--set", "batch 4096", "memory")),
    ("reproduce/--set/match_batch-past-memory", "table2",
     ("--set", "pretrain.match_batch=4096", "--set", "pretrain.match_crop=[16384, 16384]"),
     ("--set", "match_batch 4096", "memory")),
    ("reproduce/--set/pretrain-batch-zero", "table2", ("--set", "pretrain.batch=0"), ("--set", "pretrain.batch")),
    ("reproduce/--set/synth-noise-huge", "table2", ("--set", "synth.noise_sigma=1e9"),
     ("--set", "synth.noise_sigma", "[0, 64]")),
    ("reproduce/--set/gt_fraction-one", "table2", ("--set", "train.gt_fraction=1.0"),
     ("--set", "train.gt_fraction", "(0, 1)")),
    ("reproduce/--set/halvings-above-1", "table2", ("--set", "train.halvings=[0.5, 1.5]"),
     ("--set", "train.halvings")),
    ("reproduce-gt-scarcity/--seeds/zero", "gt-scarcity", ("--seeds", "0"), ("--seeds", "0")),
    ("reproduce-gt-scarcity/--gt-counts/zero", "gt-scarcity", ("--gt-counts", "0,5"), ("--gt-counts",)),
    ("reproduce-gt-scarcity/--threads/huge", "gt-scarcity", ("--threads", "1000000"), ("--threads",)),
    # typer's min/max
    ("eval/--threads/huge", "eval", ("--threads", "100000"), ("--threads",)),
    ("manifest-repair/--workers/huge", "repair", ("--workers", "100000"), ("--workers",)),
    ("student-info/--size/huge", "student-info", ("--size", "65536x64"), ("--size", "16384")),
]

NUMBER_CONFIGS = {
    "lr0-huge": ("[train]\nlr0 = 1e300\n", "[train] lr0"),
    "lr0-nan": ("[train]\nlr0 = nan\n", "[train] lr0"),
    "batch-huge": ("[train]\nbatch = 1000000000\n", "[train] batch"),
    "batch-past-memory": ("[train]\nbatch = 4096\ncrop = [16384, 16384]\n", "[train] batch"),
    "color_p-inf": ("[train]\ncolor_p = inf\n", "[train] color_p"),
    "variant-unknown": ('[run]\nvariant = "huge"\n', "[run] variant"),
    "schedule-unknown": ('[run]\nschedule = "bogus"\n', "[run] schedule"),
    "preset-unknown": ('[run]\npreset = "huge"\n', "[run] preset"),
    "seed-huge": ("[run]\nseed = 1099511627776\n", "[run] seed"),
    "workers-huge": ("[loop]\nworkers = 1000000\n", "[loop] workers"),
    "log_every-zero": ("[loop]\nlog_every = 0\n", "[loop] log_every"),
    "stop_at-negative": ("[loop]\nstop_at = -1\n", "[loop] stop_at"),
}
