"""benchmarks/profile_train.py: the conv FLOPs it counts are the student's, the shares add up, and the rates
follow from the FLOPs, the times and the peak it is given."""

from __future__ import annotations

from benchmarks.profile_train import profile_step
from distill.student.info import student_info


def test_conv_flops_are_the_students_and_rates_follow_from_times(one_thread):
    peak = {"fp32": {"gflops": 100.0}}
    run = profile_step("tiny", 128, 64, 1, "fp32", steps=1, top=40, peak=peak)
    ops = {o["op"]: o for o in run["ops"]}
    conv = ops["aten::mkldnn_convolution"]
    # the flop counter's convolution FLOPs of one forward = the student's own count (distill.student.info)
    expect = student_info("tiny", (64, 128))["flops_counted"] / 1e9
    assert abs(conv["gflop"] - expect) <= 0.02 * expect, (conv["gflop"], expect)
    # the backward computes the input and weight gradients: twice the forward's FLOPs, the first layer's input
    # gradient excepted
    assert 1.5 * expect < ops["aten::convolution_backward"]["gflop"] <= 2 * expect + 1e-6
    for o in run["ops"]:
        ms = o["forward_ms"] + o["backward_ms"]
        assert abs(ms - o["share"] * run["profiled_ms_per_step"]) <= 0.01 * run["profiled_ms_per_step"]
        if "gflops" in o:  # within the rounding of the printed GFLOP (3 decimals) and ms (2 decimals)
            tol = o["gflops"] * (0.0005 / o["gflop"] + 0.01 / ms) + 0.05
            assert abs(o["gflops"] - o["gflop"] / ms * 1e3) <= tol
            assert abs(o["fraction_of_peak"] - o["gflops"] / 100.0) <= 1e-3
    shares = [o["share"] for o in run["ops"]]
    assert shares == sorted(shares, reverse=True) and sum(shares) <= 1.0 + 1e-6
    assert run["fraction_of_peak"] == round(run["achieved_gflops"] / 100.0, 3)
