"""The TF-free bundle reader/writer against checkpoints TensorFlow 1.11 wrote (tests/data/tf_bundle)."""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest

from distill.labels.errors import DataError
from distill.teachers.tfbundle import BundleReader, read_bundle, write_bundle
from distill.teachers.tfbundle.crc import crc32c, crc32c_py, mask, unmask
from distill.teachers.tfbundle.proto import decode_entry, encode_entry
from distill.teachers.tfbundle.sstable import build_table, read_table
from tests.conftest import TF_BUNDLE as FIX

TINY = FIX / "netdef_tiny" / "snapshot-200000"
MANY = FIX / "many_keys" / "ckpt"


def test_crc32c_vectors():
    assert crc32c(b"123456789") == crc32c_py(b"123456789") == 0xE3069283
    assert crc32c(b"") == 0
    assert mask(0) == 0xA282EAD8 and mask(0xE3069283) == 0xC78AB0E5
    assert unmask(mask(0x12345678)) == 0x12345678
    data = bytes(range(256)) * 7
    assert crc32c(data[100:], crc32c(data[:100])) == crc32c_py(data)


def test_tiny_every_tensor_matches_sha256_and_values():
    manifest = json.loads((FIX / "netdef_tiny" / "manifest.json").read_text())
    r = BundleReader(TINY)
    assert r.header.num_shards == 1 and r.header.producer == 1 and r.header.endianness == 0
    assert len(r.entries) == len(manifest["tensors"]) == 36
    for t in manifest["tensors"]:
        e = r.entries[t["name"]]
        assert (e.dtype, list(e.shape), e.offset, e.size, e.crc32c) == (
            t["dtype"], t["shape"], t["offset"], t["size"], t["crc32c_masked"])
        assert hashlib.sha256(bytes(r.raw(t["name"]))).hexdigest() == t["sha256_raw"], t["name"]
    assert int(r.get("global_step")) == 200000 and r.get("global_step").shape == ()
    assert r.get("edge_cases/scalar_float32") == np.float32(-1.5)
    np.testing.assert_array_equal(r.get("edge_cases/a/b/c/d/e/f/g/h/i/j/k/many_slashes"),
                                  [[0.25, 1.25], [2.25, 3.25], [4.25, 5.25]])
    np.testing.assert_array_equal(r.get("edge_cases/float64_vector"), [1.0, -2.5, 1e-300, 3.14159, 0.0])
    np.testing.assert_array_equal(r.get("edge_cases/int32_matrix"), [[1, -2, 3], [2147483647, -2147483648, 0]])
    np.testing.assert_array_equal(r.get("edge_cases/long_name_" + "x" * 200), [7.0, 8.0])
    assert r.get("edge_cases/empty_float32").shape == (0,)
    assert list(r.get("edge_cases/string_vector")) == [b"a", b"bc", b""]
    assert r.get("net3/decoder/refine_0/deconv/kernel").shape == (4, 4, 16, 101)
    assert r.get("beta1_power") == np.float32(0.80999994)  # Adam after one step in TF 1.11


def test_many_keys_multiblock_index():
    r = BundleReader(MANY)
    names = r.names()
    assert len(names) == 9000
    assert names[0] == "many_keys/k00000/" + hashlib.sha1(b"0").hexdigest()
    assert names[8999] == "many_keys/k08999/" + hashlib.sha1(b"8999").hexdigest()
    values = read_bundle(MANY)
    np.testing.assert_array_equal([values[n] for n in names], np.arange(9000, dtype=np.float32))


@pytest.mark.parametrize("prefix", [TINY, MANY])
def test_table_writer_is_byte_identical_to_tensorflow(prefix):
    index = prefix.with_name(prefix.name + ".index")
    items = read_table(index)
    assert build_table(items) == index.read_bytes()
    for _, v in items[1:4]:
        assert encode_entry(decode_entry(v)) == v


def test_writer_roundtrip(tmp_path):
    rng = np.random.default_rng(0)
    tensors = {
        "b/kernel": rng.standard_normal((3, 3, 2, 4)).astype(np.float32),
        "a": np.array(5, dtype=np.int64),
        "c/empty": np.zeros((0, 3), np.float32),
        "d/f64": rng.standard_normal(7),
    }
    write_bundle(tmp_path / "ck", tensors)
    r = BundleReader(tmp_path / "ck")
    assert r.names() == ["a", "b/kernel", "c/empty", "d/f64"]
    for k, v in tensors.items():
        got = r.get(k)
        assert got.dtype == v.dtype and got.shape == v.shape
        np.testing.assert_array_equal(got, v)


def test_corruption_is_reported_with_the_file(tmp_path):
    for f in TINY.parent.glob("snapshot-200000.*"):
        shutil.copy(f, tmp_path / f.name)
    data = tmp_path / "snapshot-200000.data-00000-of-00001"
    blob = bytearray(data.read_bytes())
    blob[900] ^= 0xFF  # inside net1/features/conv1/kernel
    data.write_bytes(bytes(blob))
    r = BundleReader(tmp_path / "snapshot-200000")
    with pytest.raises(DataError, match="checksum mismatch"):
        r.get("net1/features/conv1/kernel")
    idx = tmp_path / "snapshot-200000.index"
    blob = bytearray(idx.read_bytes())
    blob[50] ^= 0x01
    idx.write_bytes(bytes(blob))
    with pytest.raises(DataError, match="block checksum mismatch") as err:
        BundleReader(tmp_path / "snapshot-200000")
    assert str(idx) in str(err.value)
    idx.write_bytes(b"short")
    with pytest.raises(DataError, match="too short"):
        BundleReader(tmp_path / "snapshot-200000")
    with pytest.raises(DataError, match="not found"):
        BundleReader(tmp_path / "nothing")
