"""Synthetic KITTI 2015 (+ multiview) with exact scene-flow ground truth, rendered from 3D scenes.

    from distill.synth import SynthConfig, generate_tree
    generate_tree(Path("synth"), SynthConfig(sequences=3, width=320, height=96))

Modules: config (SynthConfig, presets), rig (stereo rig, ego-motion), scene (street scenes of planar
faces and moving boxes), texture (atlas), renderer (z-buffer views), gt (D1, D2, F1, noc/occ,
obj_map), sequence (a sequence's frames as a stream), writer (the KITTI-layout tree).
"""

from distill.synth.config import DEFAULT, PRESETS, SynthConfig
from distill.synth.sequence import Frame, Sequence
from distill.synth.writer import GT_FOLDERS, SIDE_DIR, generate_tree, pending_config, read_meta

__all__ = ["DEFAULT", "GT_FOLDERS", "PRESETS", "SIDE_DIR", "Frame", "Sequence", "SynthConfig", "generate_tree",
           "pending_config", "read_meta"]
