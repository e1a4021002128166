"""Presets of `distill reproduce table2`: what data, which student, how many steps, which seeds.

paper  the paper's ablation (docs/training.md, docs/design.md): the real KITTI tree, the full model, 50k steps
       (Px→Gt 40k + 10k), lr 3e-5 halved at 25k/35k/45k, crop 896×320, batch 4, initialised from a
       FlyingThings3D run (--init). For a GPU.
cpu    the same experiment scaled to a 2-core machine: a synthetic KITTI tree of 200 sequences at 320×128
       (GT only at 10→11, LiDAR-like sparsity; proxies on all 20 pairs: 1 : 20), the tiny variant, 300 steps
       per cell on whole frames (batch 2) with a moving average of the weights (ema 0.99, ramped up from each stage's
       start), 3 seeds, every cell
       initialised from the shipped student tiny-synth320-match (pre-trained on a
       *separate* synthetic tree with dense GT on every multiview pair: the stand-in for FlyingThings3D;
       `distill reproduce pretrain` rebuilds it). Why each setting: docs/reproduce.md.
cpu-fixed-ema  the cpu experiment with a fixed-decay average: the table it gave is docs/results/table2_cpu_fixed_ema/.
cpu-frame  the cpu experiment from tiny-synth320-frame, a student that reads D1 and the flow off L1 alone
       (distill/student/views.py): the table of monocular students it gave is docs/results/table2_cpu_frame/.
cpu-translations  the cpu experiment from tiny-translations, a student taught only to match on translations of
       images (the FlyingChairs stand-in): it starts far behind its teacher, as the paper's FlyingThings3D student
       does on KITTI; 900 steps per cell, the length at which its proxy stages converge; the table it gave is
       docs/results/table2_cpu_translations/.
cpu-translations-student  cpu-translations with the shipped student tiny-synth320-long as the teacher (a network
       trained on a separate dense-GT tree, as the paper's teachers on FlyingThings3D) instead of OpenCV: the
       table it gave is docs/results/table2_cpu_translations_student/.
cpu-translations-student-1500  cpu-translations-student trained longer at a higher rate that halves early: 1500 steps
       per cell, lr 8e-4 halved after 30, 45 and 60 % of the steps, the setting that
       experiments/lr_check/rate_check.py chose on training sequences 140-159
       (docs/results/cpu_lr_check/student_rates.json), 6 seeds: the table it gave is
       docs/results/table2_cpu_translations_student_1500/.
cpu-translations-student-1500-own  the same with Px→Gt's GT stage on its own schedule (stage2_lr "own"), the
       choice made on training sequences 140-159 (docs/results/cpu_lr_check/stage2_own.json): its gt-scarcity sweep
       is docs/results/table2_cpu_translations_student_1500_own/.
cpu-translations-300  the same with 300 steps per cell and validations over the cell: the table it gave is
       docs/results/table2_cpu_translations_300/.
cpu-crop256  the cpu experiment on random 256×64 crops (batch 4) from tiny-synth320, pre-trained on such crops:
       the table it gave is docs/results/table2_cpu_crop256/.
cpu-240  a short schedule of the same experiment (240 steps per cell at 320×96, 2 seeds, a 500-step
       pre-training inside the run): the table it gave is docs/results/table2_cpu_240/.
smoke  the same pipeline on a tree of a few sequences, a handful of steps: for the test suite.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from distill.labels.errors import ConfigError
from distill.synth import SynthConfig


@dataclass(frozen=True)
class TrainKnobs:
    """The [train] section handed to `distill train` (distill.training.stages.ScheduleConfig) for every cell."""

    steps: int  # one-stage schedules; px-then-gt: steps = proxy stage + gt stage (split by gt_fraction)
    gt_fraction: float = 0.2  # Px→Gt: the paper's 40k + 10k of 50k
    batch: int = 4
    crop: tuple[int, int] = (896, 320)
    pad_to: tuple[int, int] = (1280, 384)
    lr0: float = 3e-5
    stage2_lr: str = "continue"
    val_points: int = 10  # held-out validations per cell (the learning curve; training.curves judges it)
    val_per_stage: bool = False  # val_points validations in each stage instead (LoopConfig.stage_val_points)
    color_p: float | None = None  # None: the schedule's (the paper's KITTI augmentation)
    zoom_p: float | None = None
    ema: float | None = None  # decay of the weights' moving average (None: none, as the official code)
    ema_warmup: bool = False  # ramp the average's decay up from each stage's start (Stage.ema_warmup)
    halvings: tuple[float, ...] | None = None  # fractions of the steps after which lr0 is halved (None: 0.5, 0.7, 0.9)

    def schedule_config(self, schedule: str, valid_with: str | None = None) -> dict:
        """The [train] TOML table for ``schedule``."""
        out = {"batch": self.batch, "crop": list(self.crop), "pad_to": list(self.pad_to), "lr0": self.lr0}
        if schedule == "px-then-gt":
            gt = max(1, round(self.steps * self.gt_fraction))
            out.update(steps=self.steps - gt, gt_steps=gt, stage2_lr=self.stage2_lr)
        else:
            out["steps"] = self.steps
        if valid_with:
            out["proxy_valid_with"] = valid_with
        out.update({k: v for k, v in (("color_p", self.color_p), ("zoom_p", self.zoom_p), ("ema", self.ema))
                    if v is not None})
        if self.ema_warmup:  # only when set: the cells of the presets without it keep their keys
            out["ema_warmup"] = True
        if self.halvings is not None:  # likewise
            out["halvings"] = list(self.halvings)
        return out


@dataclass(frozen=True)
class Pretrain:
    """The FlyingThings3D stand-in: a separate synthetic tree with dense GT, trained with the FT3D loss form."""

    synth: SynthConfig
    steps: int  # on the tree's dense GT (0: the translations of match_steps alone, then the validated stage)
    lr0: float = 1e-4
    batch: int = 4
    crop: tuple[int, int] = (768, 384)
    color_p: float = 1.0  # FlyingThings3D's colour augmentation (the official pre-training always applies it)
    zoom_p: float = 0.5
    ema: float = 0.0  # decay of the weights' moving average (Stage.ema; 0: none)
    # a first stage on pure translations of the tree's own training images (distill.training.translations), at lr0
    # constant on random match_crop windows: it teaches the correlations to carry the answer (0: none)
    match_steps: int = 0
    match_batch: int = 4
    match_crop: tuple[int, int] = (128, 64)
    model: dict = field(default_factory=dict)  # DwarfConfig overrides of the variant (build_student(variant, **model))


# the tiny variant before it took He init and the correlation of unit features (distill/student/variants.py): the
# students trained that way ignore R1, L2 and R2 (distill/student/views.py)
OFFICIAL_TINY = {"init": "xavier", "cosine": False}


@dataclass(frozen=True)
class ReproPreset:
    name: str
    variant: str
    train: TrainKnobs
    train_preset: str  # distill.training.stages preset whose structure the cells use ("ablation" | "smoke")
    seeds: int
    synth: SynthConfig | None = None  # the KITTI stand-in generated into OUT when --root is omitted
    pretrain: Pretrain | None = None  # None: --init is required (unless shipped_init)
    shipped_init: str | None = None  # a student of distill/student/pretrained/ (sha256 checked) instead of pre-training
    scarcity_counts: tuple[int, ...] = (8, 32, 160)  # `reproduce gt-scarcity`: numbers of GT sequences
    scarcity_seeds: int = 2
    heldout: tuple[int, ...] | None = None  # None: distill.train.split_sequences (160–199 on a full tree)
    teacher: str = "distill.reproduce.teacher:RawOpenCVTeacher"
    teacher_kwargs: dict = field(default_factory=dict)
    gen_workers: int = 0  # 0: in-process (no dask) for small trees
    loader_workers: int = 1
    cost: str = ""


CPU = ReproPreset(
    name="cpu", variant="tiny", train_preset="ablation", seeds=3,
    train=TrainKnobs(steps=300, gt_fraction=0.2, batch=2, crop=(320, 128), pad_to=(320, 128), lr0=1e-4,
                     color_p=0.0, zoom_p=0.0, val_points=20, val_per_stage=True, ema=0.99, ema_warmup=True),
    synth=SynthConfig(sequences=200, width=320, height=128, seed=2020),
    shipped_init="tiny-synth320-match",
    teacher_kwargs={"num_disparities": "64"}, gen_workers=2, loader_workers=1,
    cost="46 min on a 2-core machine with two processes on one --out for the 15 cells of 300 steps and the proxies' "
         "scoring (80 min of cell training), then 22 min for the 8 more gt-scarcity cells, after 8 min of synthesis "
         "and labelling (200 synthetic sequences at 320x128, tiny)")

# cpu-translations with a network teacher in place of OpenCV: the shipped tiny-synth320-long, trained on the
# dense GT of its own tree as the paper's teachers on FlyingThings3D, labels the proxies (distill.teachers.student)
CPU_TRANSLATIONS_STUDENT = replace(
    CPU, name="cpu-translations-student", shipped_init="tiny-translations", train=replace(CPU.train, steps=900),
    teacher="distill.student_teacher:StudentTeacher", teacher_kwargs={"weights": "tiny-synth320-long"},
    cost="79 min on a 2-core machine with two processes on one --out: 6 min labelling the 3200 pairs with the "
         "shipped student, then the 12 cells of 900 steps (140 min of cell training; a make demo run beside them "
         "for 17 min), then 42 min for the 8 gt-scarcity cells of --gt-sequences 8,32,160, with the cpu run's "
         "tree")

# cpu-translations-student at the setting experiments/lr_check/rate_check.py chose on training sequences 140-159
# (docs/results/cpu_lr_check/student_rates.json): the shortest length and there the largest rate at which
# every row's cell meets the convergence rule; the rate's last halving lies before every stage's last fifth
# 6 seeds: with 3 its Gt and Px→Gt rows lay within the seed spread on F1, and an exact permutation test over
# 3 seeds against 3 cannot give p below 0.1 (distill.reproduce.table.permutation_p)
CPU_TRANSLATIONS_STUDENT_1500 = replace(
    CPU_TRANSLATIONS_STUDENT, name="cpu-translations-student-1500", seeds=6,
    train=replace(CPU.train, steps=1500, lr0=8e-4, halvings=(0.3, 0.45, 0.6)),
    cost="210 min on a 2-core machine with two processes on one --out: 3 min labelling the 3200 pairs with the "
         "shipped student, then the 24 cells of 1500 steps (407 min of cell training, 931-1212 s each), with "
         "the cpu run's tree")

PRESETS: dict[str, ReproPreset] = {
    "smoke": ReproPreset(
        name="smoke", variant="tiny", train_preset="smoke", seeds=1,
        train=TrainKnobs(steps=4, gt_fraction=0.5, batch=2, crop=(128, 64), pad_to=(192, 64), lr0=1e-4),
        synth=SynthConfig(sequences=4, width=192, height=64, seed=7, frames=12),
        pretrain=Pretrain(SynthConfig(sequences=1, width=192, height=64, seed=1007, frames=12), steps=3, batch=2,
                          crop=(128, 64), match_steps=2),
        heldout=(3,), teacher_kwargs={"num_disparities": "32"}, loader_workers=0, scarcity_counts=(1, 3),
        scarcity_seeds=1,
        cost="about a minute on 2 cores (4 sequences of 192x64, 4-step cells)"),
    "cpu": CPU,
    # the same experiment on random crops from the student pre-trained on such crops (docs/results/table2_cpu_crop256/);
    # it and cpu-frame keep the fixed-decay average their tables were run with; they, cpu-fixed-ema and
    # cpu-translations-300 keep the validations over the cell (not per stage) of their committed tables
    "cpu-crop256": replace(
        CPU, name="cpu-crop256", train=replace(CPU.train, batch=4, crop=(256, 64), ema_warmup=False,
                                               val_per_stage=False),
        shipped_init="tiny-synth320",
        cost="96 min on a 2-core machine with two processes on one --out for the 15 cells of 300 steps and the 8 "
             "gt-scarcity cells (other jobs shared the cores for about a third of it), after 8 min of synthesis and "
             "labelling (200 synthetic sequences at 320x128, tiny)"),
    # the cpu experiment with the fixed-decay average (docs/results/table2_cpu_fixed_ema/): its Px→Gt cells end
    # mostly at their proxy stage's weights (docs/training.md, "Ramping the decay up")
    "cpu-fixed-ema": replace(
        CPU, name="cpu-fixed-ema", train=replace(CPU.train, ema_warmup=False, val_per_stage=False),
        cost="about 45 min on a 2-core machine with two processes on one --out for the 15 cells of 300 steps (87 "
             "min of cell training, halved; 11 of them took 35 min), then 23 min for the 8 more gt-scarcity cells, "
             "after 8 min of synthesis and labelling (200 synthetic sequences at 320x128, tiny)"),
    # the cpu experiment from the monocular student tiny-synth320-frame (docs/results/table2_cpu_frame/)
    "cpu-frame": replace(
        CPU, name="cpu-frame", train=replace(CPU.train, ema_warmup=False, val_per_stage=False),
        shipped_init="tiny-synth320-frame",
        cost="75 min on a 2-core machine with two processes on one --out for the 15 cells of 300 steps (a test-suite "
             "run shared the cores for 20 min of it), then 26 min for the 8 more gt-scarcity cells, after 8 min of "
             "synthesis and labelling (200 synthetic sequences at 320x128, tiny)"),
    # the cpu experiment from a student that starts far behind its teacher (docs/results/table2_cpu_translations/)
    # 900 steps: at 300 its proxy stages still fell; 900 (Px→Gt 720 + 180) is the length at which Px→Gt meets the
    # convergence rule in both stages on training sequences 140–159 (docs/results/cpu_lr_check/translations.json)
    "cpu-translations": replace(
        CPU, name="cpu-translations", shipped_init="tiny-translations", train=replace(CPU.train, steps=900),
        cost="82 min on a 2-core machine with two processes on one --out for the 15 cells of 900 steps (152 min of "
             "cell training), then 24 min for the 4 gt-scarcity cells of N = 8, 57 min for the 4 of N = 16 (beside "
             "other jobs) and 20 min for the 4 of N = 32 (--gt-sequences 8,16,32,160), with the cpu "
             "run's tree and labels (8 min of synthesis and labelling otherwise)"),
    "cpu-translations-student": CPU_TRANSLATIONS_STUDENT,
    "cpu-translations-student-1500": CPU_TRANSLATIONS_STUDENT_1500,
    # cpu-translations-student-1500 with Px→Gt's GT stage on its own schedule (stage2_lr "own": lr0 again, halved
    # after the same fractions of the GT stage's steps), the choice experiments/lr_check/lr_check.py made on training
    # sequences 140-159 (docs/results/cpu_lr_check/stage2_own.json); only the Px→Gt cells' keys differ from the
    # 1500 preset's
    "cpu-translations-student-1500-own": replace(
        CPU_TRANSLATIONS_STUDENT_1500, name="cpu-translations-student-1500-own",
        train=replace(CPU_TRANSLATIONS_STUDENT_1500.train, stage2_lr="own"), scarcity_counts=(16, 32, 160),
        cost="its gt-scarcity sweep (N = 16, 32, 160, 2 seeds), two processes, in an --out holding the 1500 run's "
             "labels and the 6 Px→Gt cells of its table (experiments/lr_check/lr_check.py --val 0 writes them with the "
             "keys reproduce gives them; about 62 min with two processes) but no Gt cell: 61 min for the 4 cells of "
             "N = 32 and the 2 Gt cells of N = 160, then 41 min for the 4 of N = 16 (1135-1249 s a cell); with the "
             "1500 table and its sweep in the --out, 6 cells (about 61 min)"),
    # the 300-step table of docs/results/table2_cpu_translations_300/ (validations over the cell)
    "cpu-translations-300": replace(
        CPU, name="cpu-translations-300", shipped_init="tiny-translations",
        train=replace(CPU.train, val_per_stage=False),
        cost="32 min on a 2-core machine with two processes on one --out for the 15 cells of 300 steps (59 min of cell "
             "training), then 24 min for the 12 more gt-scarcity cells of --gt-sequences 8,16,32,160, with the cpu "
             "run's tree and labels (8 min of synthesis and labelling otherwise)"),
    # the short schedule of docs/results/table2_cpu_240/: 240 steps from a 500-step pre-training done in the run
    "cpu-240": ReproPreset(
        name="cpu-240", variant="tiny", train_preset="ablation", seeds=2,
        train=TrainKnobs(steps=240, gt_fraction=0.2, batch=4, crop=(256, 64), pad_to=(320, 96), lr0=1e-4),
        synth=SynthConfig(sequences=200, width=320, height=96, seed=2020),
        pretrain=Pretrain(SynthConfig(sequences=40, width=320, height=96, seed=9001), steps=500, lr0=5e-4,
                          crop=(256, 64), model=OFFICIAL_TINY),
        teacher_kwargs={"num_disparities": "64"}, gen_workers=2, loader_workers=1,
        cost="38 min of training plus 10 min of synthesis on a 2-core machine"),
    "paper": ReproPreset(
        name="paper", variant="full", train_preset="ablation", seeds=1,
        train=TrainKnobs(steps=50_000, gt_fraction=0.2), teacher="netdef-sceneflow", gen_workers=1,
        loader_workers=4, cost="days of GPU time: 10 runs of 50k steps at 896x320 plus 3200 proxy labellings"),
}


def get_preset(name: str) -> ReproPreset:
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]


@dataclass(frozen=True)
class StudentRecipe:
    """A pre-trained student the repository ships (distill/student/pretrained/): how ``distill reproduce pretrain``
    rebuilds it. ``heldout`` sequences of the tree are never trained on; their dense multiview GT is the
    learning curve (distill.training.curves) and the figures recorded beside the weights."""

    name: str
    variant: str
    pretrain: Pretrain
    heldout: tuple[int, ...]
    val_every: int
    threads: int = 2  # torch threads of the training process


PRETRAIN_TREE = SynthConfig(sequences=48, width=320, height=128, seed=9001)  # the shipped students' own tree

STUDENTS: dict[str, StudentRecipe] = {
    # cpu-crop256's initialisation: dense synthetic GT at 320×128, on a tree of its own;
    # random 256×64 crops and no other augmentation (the fastest regime measured to learn on 2 cores)
    "tiny-synth320": StudentRecipe(
        name="tiny-synth320", variant="tiny", heldout=(44, 45, 46, 47), val_every=250,
        pretrain=Pretrain(PRETRAIN_TREE, steps=2000, lr0=1e-3, batch=4, crop=(256, 64), color_p=0.0, zoom_p=0.0,
                          model=OFFICIAL_TINY), threads=2),
    # the same tree and loss on whole 320×128 frames (batch 2, about the pixels of four 256×64 crops) with the
    # weights averaged: a random 256×64 crop holds the bottom row or the side columns, where the flow is longest,
    # in 1 of 65 draws (docs/training.md, "Crops and the image border")
    "tiny-synth320-frame": StudentRecipe(
        name="tiny-synth320-frame", variant="tiny", heldout=(44, 45, 46, 47), val_every=250,
        pretrain=Pretrain(PRETRAIN_TREE, steps=3000, lr0=1e-3, batch=2, crop=(320, 128), color_p=0.0, zoom_p=0.0,
                          ema=0.99, model=OFFICIAL_TINY), threads=1),
    # the tiny variant as it stands (He init, correlation of unit features), first taught to match on pure
    # translations of the tree's images (Pretrain.match_steps): it uses R1, L2 and R2 (distill/student/views.py), which
    # the two above, trained from scratch on the tree alone, do not
    "tiny-synth320-match": StudentRecipe(
        name="tiny-synth320-match", variant="tiny", heldout=(44, 45, 46, 47), val_every=250,
        pretrain=Pretrain(PRETRAIN_TREE, steps=1500, lr0=1e-3, batch=2, crop=(320, 128), color_p=0.0, zoom_p=0.0,
                          ema=0.99, match_steps=400), threads=2),
    # tiny-synth320-match trained twice as long on the tree (over the last 20 % of its 1500 steps Fl-all still fell
    # 21 %; over those of 3000 it meets the convergence rule): make demo's start. The cpu preset keeps
    # tiny-synth320-match, the start its tables were measured from
    "tiny-synth320-long": StudentRecipe(
        name="tiny-synth320-long", variant="tiny", heldout=(44, 45, 46, 47), val_every=250,
        pretrain=Pretrain(PRETRAIN_TREE, steps=3000, lr0=1e-3, batch=2, crop=(320, 128), color_p=0.0, zoom_p=0.0,
                          ema=0.99, match_steps=400), threads=2),
    # the FlyingChairs stand-in: only the translations stage of tiny-synth320-match (steps 0), so it matches but has
    # never seen a street scene; on the cpu tree it starts far behind the OpenCV teacher (cpu-translations)
    "tiny-translations": StudentRecipe(
        name="tiny-translations", variant="tiny", heldout=(44, 45, 46, 47), val_every=100,
        pretrain=Pretrain(PRETRAIN_TREE, steps=0, lr0=1e-3, batch=2, crop=(320, 128), color_p=0.0, zoom_p=0.0,
                          match_steps=400), threads=2),
}
