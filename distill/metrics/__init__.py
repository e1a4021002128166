"""The KITTI devkit's scene-flow metrics, exactly, in numpy; EPE helpers; FlyingThings3D EPE.

Usable during training: every function takes numpy arrays or torch tensors (``.detach().cpu()`` is done
for you); nothing here imports torch.
"""

from distill.metrics.counts import (
    COUNTER_NAMES,
    METRICS,
    RATE_NAMES,
    Counts,
    devkit_accumulate,
    devkit_rates,
    format_stats_line,
)
from distill.metrics.dirs import EvalResult, evaluate_dirs, write_stats
from distill.metrics.epe import disp_error, epe, epe_disp, epe_flow, flow_error, ft3d_epe, ft3d_mean
from distill.metrics.interpolate import interpolate_disparity, interpolate_flow
from distill.metrics.outliers import (
    EpeSum,
    count,
    disp_outliers,
    evaluate_sample,
    evaluate_sample_detailed,
    flow_outliers,
)

__all__ = [
    "COUNTER_NAMES",
    "METRICS",
    "RATE_NAMES",
    "Counts",
    "EpeSum",
    "EvalResult",
    "count",
    "devkit_accumulate",
    "devkit_rates",
    "disp_error",
    "disp_outliers",
    "epe",
    "epe_disp",
    "epe_flow",
    "evaluate_dirs",
    "evaluate_sample",
    "evaluate_sample_detailed",
    "flow_error",
    "flow_outliers",
    "format_stats_line",
    "ft3d_epe",
    "ft3d_mean",
    "interpolate_disparity",
    "interpolate_flow",
    "write_stats",
]
