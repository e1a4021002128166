#!/usr/bin/env bash
# make demo: the main job end to end on the embedded synthetic data.
set -euo pipefail
OUT=${1:-demo_out}
D=.venv/bin/distill
mkdir -p "$OUT"
$D --help >/dev/null
echo "demo: stages land issue by issue; running what exists" >&2
