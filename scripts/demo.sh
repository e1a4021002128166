#!/usr/bin/env bash
# make demo: the main job end to end on the embedded synthetic data (no download, CPU only):
# synthetic KITTI → splits → OpenCV proxy labels + GT import (HDF5 shards, Parquet manifests) → verify and
# score the labels → fine-tune the shipped pre-trained tiny DWARF student Px→Gt → predict → devkit eval → a picture.
set -euo pipefail
OUT=${1:-demo_out}
D=${DISTILL:-.venv/bin/distill}
step() { printf '\n== %s\n' "$*" >&2; }

step "1/9 synthetic KITTI tree (4 sequences, 320x128, 21 frames; dense GT for every pair)"
$D synth "$OUT/kitti" --preset demo
step "2/9 what discovery finds"
$D splits --root "$OUT/kitti"
step "3/9 OpenCV teacher labels the multiview pairs of the training sequences 0-2 (dask, 1 worker)"
$D generate --root "$OUT/kitti" --split multiview --teacher opencv --sequences 0-2 --out "$OUT/labels/proxies" --workers 1
step "4/9 KITTI GT (pair 10->11) into the same format"
$D generate --root "$OUT/kitti" --split training --teacher gt --out "$OUT/labels/gt" --workers 0
step "5/9 the labels: stats, integrity, and their quality against the synthetic GT"
$D manifest stats "$OUT/labels/proxies"
$D manifest verify "$OUT/labels/proxies"
$D manifest quality "$OUT/labels/proxies"
INIT=distill/student/pretrained/tiny-synth320-long.pt
step "6/9 fine-tune the pre-trained tiny student ($INIT): 100 steps on the proxies, then 25 on GT (configs/demo.toml; validation on sequence 3)"
$D train --schedule px-then-gt --preset smoke --variant tiny --config configs/demo.toml --init "$INIT" \
  --root "$OUT/kitti" --labels "$OUT/labels/proxies" --gt-labels "$OUT/labels/gt" --out "$OUT/run" --workers 1 \
  --device cpu --resume > "$OUT/train.json"
CKPT=$(ls "$OUT"/run/stage*_*.pt | sort | tail -n 1)
step "7/9 predict the held-out sequence in the KITTI submission layout ($CKPT)"
$D predict --checkpoint "$CKPT" --root "$OUT/kitti" --split training --sequences 3 --out "$OUT/pred"
step "8/9 devkit-exact evaluation"
$D eval --gt "$OUT/kitti/data_scene_flow/training" --pred "$OUT/pred"
step "9/9 a picture: images, flow, disparity and error maps"
$D show --gt "$OUT/kitti/data_scene_flow/training" --pred "$OUT/pred" --seq 3 --out "$OUT/panel_000003.png"
printf '\ndemo finished: %s (labels/, run/, pred/, panel_000003.png)\n' "$OUT" >&2
