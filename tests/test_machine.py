"""distill.machine: what a result records of its machine, and the per-machine training precision."""

import socket

import pytest

from distill.labels.errors import ConfigError
from distill.machine import cpu_features, free_port, machine, native_bf16, train_precision


def test_auto_trains_bf16_only_on_a_cpu_with_native_bf16():
    assert train_precision("auto", "cpu", ["avx2", "fma"]) == (
        "fp32", "auto: this CPU has no native bf16 (avx512_bf16 or AMX), where bf16 autocast is slower than fp32")
    assert train_precision("auto", "cpu", ["avx512f"])[0] == "fp32"  # AVX-512 without its bf16 dot products
    assert train_precision("auto", "cpu", ["avx512f", "avx512_bf16"])[0] == "bf16"
    assert train_precision("auto", "cpu", ["avx512f", "amx_tile", "amx_bf16"])[0] == "bf16"
    assert train_precision("auto", "cuda:0", ["amx_bf16"])[0] == "fp32"  # not measured on GPUs
    assert train_precision("bf16", "cpu", ["avx2"]) == ("bf16", "as asked")
    assert train_precision("auto", "cpu")[0] == ("bf16" if native_bf16() else "fp32")
    assert native_bf16(["avx512_bf16"]) and native_bf16(["amx_bf16"]) and not native_bf16(["avx512f", "avx2"])


def test_a_precision_that_is_not_one_is_refused():
    with pytest.raises(ConfigError, match="precision must be one of auto, fp32, bf16, got 'fp16'"):
        train_precision("fp16", "cpu")


def test_machine_names_the_cpu_and_its_features():
    info = machine()
    assert info["cpu_count"] >= 1 and info["cpu_features"] == cpu_features()
    assert set(info["cpu_features"]) <= {"avx2", "fma", "avx512f", "avx512_bf16", "amx_tile", "amx_bf16"}


def test_free_port_can_be_listened_on():
    port = free_port()
    assert 1024 <= port <= 65535
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen()
        assert s.getsockname()[1] == port
