#!/usr/bin/env bash
# The one prepared GPU check (run through the device tool from the repository root; see README "GPU").
#   run: bash benchmarks/device_check.sh        (writes JSON and logs to $OUT, default ./device_out)
# Uses the machine's own python with torch (the device machine reaches no package index): it checks that
# CUDA works, then times the student's forward at 1280x384 per variant in fp32, bf16 and fp16 (the goal: the
# full model under 20 ms on an H100; CUDA graphs and torch.compile allowed), a training step per variant at
# 896x320 batch 4 in fp32 and bf16, the step under DistributedDataParallel with nccl on one device (torchrun),
# and the teachers. Each step has its own time limit so one slow part cannot eat the whole device slot; the
# rest still runs. The limits add up to 540 s: one device call may run 600 s (give the run timeout_s=590).
# Checked on the CPU with the device's package set (no hdf5plugin, dask, crc32c): every bench imports and runs
# there; the CUDA-only paths (graphs, fp16, nccl, compile on CUDA) have no CPU stand-in.
set -u
OUT=${OUT:-device_out}
mkdir -p "$OUT"
PY=${PYTHON:-python3}
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
step() {  # step NAME SECONDS CMD...: stdout -> $OUT/NAME.json, stderr -> $OUT/NAME.log
    local name=$1 limit=$2; shift 2
    echo "== $name (limit ${limit}s)"
    timeout "$limit" "$@" >"$OUT/$name.json" 2>"$OUT/$name.log"; echo "rc=$? $name" | tee -a "$OUT/steps.txt"
}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
"$PY" -c "import torch; print(torch.__version__, torch.cuda.is_available(), torch.cuda.get_device_name(0))" \
    | tee -a "$OUT/gpu.txt" || { echo "no torch with CUDA for $PY" | tee -a "$OUT/gpu.txt"; exit 2; }
step student_fwd 170 "$PY" benchmarks/bench_student.py --device cuda --variants full,baseline,tiny --cuda-graphs
step student_fwd_compile 120 "$PY" benchmarks/bench_student.py --device cuda --variants full --compile --cuda-graphs --precisions bf16
step train_step 90 "$PY" benchmarks/bench_train.py --device cuda --steps 5 --warmup 2
step train_step_bf16 50 "$PY" benchmarks/bench_train.py --device cuda --steps 5 --warmup 2 --precision bf16 \
    --variants full,tiny
step train_ddp_nccl 50 "$PY" -m torch.distributed.run --standalone --nproc_per_node 1 benchmarks/bench_train.py \
    --device cuda --ddp --steps 5 --warmup 2 --variants full,tiny
step teachers 60 "$PY" benchmarks/bench_teachers.py --device cuda
