"""benchmarks/profile_train.py: the convs' FLOPs it counts are the student's, and the shares add up."""

from __future__ import annotations

from benchmarks.profile_train import profile_step
from distill.student.info import student_info


def test_conv_flops_are_the_students_and_the_bound_follows_the_shares(one_thread):
    run = profile_step("tiny", 128, 64, 1, 1)
    conv = run["conv"]
    # the profiler's conv2d/conv_transpose2d FLOPs of one forward = the student's own count (distill.student.info)
    expect = student_info("tiny", (64, 128))["flops_counted"] / 1e9
    assert abs(conv["forward_gflop"] - expect) <= 0.02 * expect, (conv["forward_gflop"], expect)
    assert 0 < conv["share"] < 1 and conv["forward_s"] > 0 and conv["backward_s"] > 0
    assert abs(run["conv_bound_speedup"] - 1 / conv["share"]) <= 0.01 * run["conv_bound_speedup"]
    assert sum(op["share"] for op in run["top_ops"]) <= 1.0 + 1e-6
    assert run["top_ops"][0]["share"] >= run["top_ops"][-1]["share"]
