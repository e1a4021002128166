"""Training the DWARF student: a plan over manifests, a loop with exact resume, schedules as data.

    plan.py    TrainRequest (in-memory configs) -> Plan: stages, per-stage selections, the opened LabelStores, split;
               an experiment's changes of a plan (with_label_transform, with_items, without_halvings)
    run.py     execute a Plan: model, datasets, DDP set-up, validation, TensorBoard, per-stage exports, RUN/config.toml
    loop.py    the training loop over stages (LoopConfig, Hooks, train) and its resume state (RUN/state.pt)
    stages.py  training schedules as data: Stage, Selection, ScheduleConfig, build_schedule, the presets
    lr.py      learning-rate schedules: piecewise-constant LRSchedule and its pure functions of the step
    image_tree.py  before a run: --root holds the images its labels were made from
    skipped.py  the line a run prints about the samples of its selection it skips, and why

`distill train` (distill/cli/train.py), `distill reproduce` (distill/reproduce/) and the tests call
``make_plan`` and ``run``; the augmentation's parameters are ``distill.training.augment.Augment``.
"""
