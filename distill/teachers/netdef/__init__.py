"""The ECCV'18 netdef teachers (Ilg et al.) in PyTorch: DispNet-CSS, FlowNet-CSS and the SceneFlow occ-fill
FlowNet-S, with TF-checkpoint import. docs/teachers_netdef.md."""
