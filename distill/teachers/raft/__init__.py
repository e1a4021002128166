"""RAFT and RAFT-small optical-flow teachers (Teed & Deng, ECCV 2020): the princeton-vl/RAFT architecture, loading
its released checkpoints and torchvision's (docs/teachers_raft.md).

Modules: encoders, corr, update, model, weights (checkpoint import), teacher (the adapter).
"""
