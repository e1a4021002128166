"""Parsers that never crash: every reader of outside data, fed arbitrary bytes and damaged valid files (hypothesis).

Readers: KITTI PNGs (image, disparity, flow, obj_map), PFM, .flo, calib_cam_to_cam, the TF checkpoint index, HDF5
shards (raw and through LabelStore, new and older format) and Parquet manifest tables. Each input must give the
project's DataError naming the file, or a value the reader may return:
- formats with checksums (PNG's CRCs, the checkpoint index's block CRCs, shards, Parquet pages): the original
  value exactly; a damaged byte is never decoded into another value;
- formats without (PFM, .flo, calibration text): an array of the size the header declares, finite, or a
  calibration with finite positive focal lengths and baseline (a changed data byte changes a value, which no
  reader can tell).
Never another exception, a crash or a hang. The counts of parsers and examples are reliability figures.
"""

from __future__ import annotations

import json
import math
import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from distill.labels.calib import Calib, format_calib_cam_to_cam, read_calib_cam_to_cam
from distill.labels.errors import DataError
from distill.labels.flo import read_flo, write_flo
from distill.labels.kitti_png import (
    PNG_MAGIC,
    read_disp_png,
    read_flow_png,
    read_image,
    read_obj_map,
    write_disp_png,
    write_flow_png,
    write_image,
    write_obj_map,
)
from distill.labels.manifest import Manifest
from distill.labels.pfm import read_pfm, write_pfm
from distill.labels.schema import Labels
from distill.labels.shard import ShardEntry, open_shard, read_images, read_labels, verify_shard, write_shard
from distill.labels.store import LabelStore
from tests.reliability.figures import record

EXAMPLES = 60
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
H, W = 12, 20


def _refused(read, path: Path, *also: Path):
    """``read(path)``'s value, or None when it raised a DataError naming ``path`` (or one of ``also``)."""
    try:
        return read(path)
    except DataError as e:
        assert e.path in (path, *also), f"DataError names {e.path}, not {path}"
        return None


def _same(a, b) -> bool:
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return a.dtype == b.dtype and np.array_equal(a, b)


@st.composite
def damaged(draw, original: bytes) -> bytes:
    """``original`` with one damage: a changed byte, a cut, inserted bytes or an overwritten run."""
    n = len(original)
    kind = draw(st.sampled_from(["flip", "cut", "insert", "overwrite"]))
    at = draw(st.integers(0, n - 1))
    if kind == "flip":
        return original[:at] + bytes([original[at] ^ draw(st.integers(1, 255))]) + original[at + 1:]
    if kind == "cut":
        return original[:at]
    if kind == "insert":
        return original[:at] + draw(st.binary(min_size=1, max_size=16)) + original[at:]
    run = draw(st.binary(min_size=1, max_size=32))
    return original[:at] + run + original[at + len(run):]


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> dict:
    """One valid file of each kind, written by the project's writers, and what each reads back as."""
    d = tmp_path_factory.mktemp("fuzz_valid")
    rng = np.random.default_rng(0)
    write_image(d / "img.png", rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
    write_disp_png(d / "disp.png", rng.uniform(0, 90, (H, W)).astype(np.float32))
    write_flow_png(d / "flow.png", rng.uniform(-40, 40, (H, W, 2)).astype(np.float32))
    write_obj_map(d / "obj.png", rng.integers(0, 4, (H, W)).astype(np.uint8))
    write_pfm(d / "a.pfm", rng.normal(size=(H, W)).astype(np.float32))
    write_pfm(d / "b.pfm", rng.normal(size=(H, W, 3)).astype(np.float32))
    write_flo(d / "a.flo", rng.normal(size=(H, W, 2)).astype(np.float32))
    (d / "calib.txt").write_text(format_calib_cam_to_cam(Calib(721.5, 721.5, 609.6, 172.9, 0.54, (1242, 375))))
    return {"dir": d}


PNG_READERS = {"img.png": read_image, "disp.png": read_disp_png, "flow.png": read_flow_png, "obj.png": read_obj_map}


@pytest.fixture
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz_work")


# -- KITTI PNGs ---------------------------------------------------------------------------------------------


@FUZZ
@given(data=st.binary(max_size=512))
def test_png_readers_refuse_arbitrary_bytes(work, data):
    p = work / "x.png"
    p.write_bytes(data)
    for read in PNG_READERS.values():
        assert _refused(read, p) is None
    record("fuzz_examples")


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


@FUZZ
@given(w=st.sampled_from([0, 1, 5, 20, 1 << 15, 1 << 16, 1 << 24, 0xFFFFFFFF]),
       h=st.sampled_from([0, 1, 7, 12, 1 << 16, 1 << 20]),
       depth=st.sampled_from([1, 2, 4, 8, 16, 3]), colour=st.sampled_from([0, 2, 3, 4, 6, 5]),
       pixels=st.binary(max_size=256), compress=st.booleans())
@example(w=1 << 16, h=1 << 16, depth=1, colour=0, pixels=b"", compress=True)  # was cv2.error (OpenCV's size limit)
@example(w=1 << 15, h=1 << 20, depth=16, colour=2, pixels=b"\0" * 64, compress=True)  # 64 GiB claimed by 100 bytes
def test_png_readers_refuse_forged_headers(work, w, h, depth, colour, pixels, compress):
    """A well-formed PNG (valid CRCs) whose IHDR claims any size, depth or colour type over any pixel data: a
    DataError, or an image of the size IHDR states. A huge claimed size over a few bytes is refused before the
    decoder allocates it."""
    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0)
    body = zlib.compress(pixels) if compress else pixels
    p = work / "forged.png"
    p.write_bytes(PNG_MAGIC + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", body) + _chunk(b"IEND", b""))
    for read in PNG_READERS.values():
        got = _refused(read, p)
        if got is not None:
            arr = got[0] if isinstance(got, tuple) else got
            assert arr.shape[:2] == (h, w)
    record("fuzz_examples")


@FUZZ
@given(data=st.data())
def test_png_readers_refuse_damaged_files(valid, work, data):
    name = data.draw(st.sampled_from(sorted(PNG_READERS)))
    original = (valid["dir"] / name).read_bytes()
    p = work / name
    p.write_bytes(data.draw(damaged(original)))
    got = _refused(PNG_READERS[name], p)
    assert got is None or _same(got, PNG_READERS[name](valid["dir"] / name))
    record("fuzz_examples")


# -- PFM and .flo -----------------------------------------------------------------------------------------------


def _plausible_array(got, shape) -> None:
    assert got.dtype == np.float32 and got.shape == shape and np.isfinite(got).all()


@FUZZ
@given(data=st.binary(max_size=512))
def test_pfm_and_flo_refuse_arbitrary_bytes(work, data):
    for read, name in ((read_pfm, "x.pfm"), (read_flo, "x.flo")):
        p = work / name
        p.write_bytes(data)
        assert _refused(read, p) is None
    record("fuzz_examples")


@FUZZ
@given(kind=st.sampled_from([b"PF", b"Pf", b"P5", b"pf"]), w=st.integers(-3, 1 << 40), h=st.integers(-3, 40),
       scale=st.sampled_from([b"-1.0", b"1.0", b"0", b"nan", b"-inf", b"x"]), same_line=st.booleans(),
       body=st.binary(max_size=600))
def test_pfm_refuses_forged_headers(work, kind, w, h, scale, same_line, body):
    """Any header over any data: refused unless the data is exactly the W·H·C finite floats it declares."""
    head = kind + b"\n" + f"{w} {h}".encode() + (b" " + scale + b"\n" if same_line else b"\n" + scale + b"\n")
    p = work / "forged.pfm"
    p.write_bytes(head + body)
    got = _refused(read_pfm, p)
    if got is not None:
        _plausible_array(got, (h, w) if kind == b"Pf" else (h, w, 3))
    record("fuzz_examples")


@FUZZ
@given(data=st.data())
def test_pfm_and_flo_refuse_damaged_files(valid, work, data):
    name = data.draw(st.sampled_from(["a.pfm", "b.pfm", "a.flo"]))
    read = read_flo if name.endswith(".flo") else read_pfm
    ref = read(valid["dir"] / name)
    p = work / name
    p.write_bytes(data.draw(damaged((valid["dir"] / name).read_bytes())))
    got = _refused(read, p)
    if got is not None:  # no checksum: a changed data byte changes a value, never the size or finiteness
        _plausible_array(got, ref.shape)
    record("fuzz_examples")


# -- calibration ----------------------------------------------------------------------------------------------

_NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-10**30, 10**30).map(str),
                    st.sampled_from(["nan", "inf", "-inf", "1e400", "x", ""]))


_P2 = "7.215377e+02 0 6.095593e+02 0 0 7.215377e+02 1.728540e+02 0 0 0 1 0".split()
_P3 = "7.215377e+02 0 6.095593e+02 -3.875744e+02 0 7.215377e+02 1.728540e+02 0 0 0 1 0".split()


def _plausible_calib(c: Calib) -> None:
    assert all(math.isfinite(v) for v in (c.fx, c.fy, c.cx, c.cy, c.baseline))
    assert c.fx > 0 and c.fy > 0 and c.baseline > 0
    assert c.size is None or all(isinstance(v, int) and v > 0 for v in c.size)


@FUZZ
@given(lines=st.lists(st.tuples(st.sampled_from(["P_rect_02", "P_rect_03", "S_rect_02", "K_02", "calib_time", "x"]),
                                st.lists(_NUMBER, max_size=13)), max_size=5),
       noise=st.binary(max_size=64))
@example(lines=[("P_rect_02", _P2), ("P_rect_03", _P3), ("S_rect_02", ["nan", "375"])], noise=b"")  # was ValueError
@example(lines=[("P_rect_02", ["nan", *_P2[1:]]), ("P_rect_03", _P3)], noise=b"")  # was accepted: fx = nan
@example(lines=[("P_rect_02", _P2), ("P_rect_03", _P2)], noise=b"")  # was accepted: baseline 0
def test_calib_refuses_garbage(work, lines, noise):
    p = work / "calib.txt"
    p.write_bytes("".join(f"{k}: {' '.join(v)}\n" for k, v in lines).encode() + noise)
    got = _refused(read_calib_cam_to_cam, p)
    if got is not None:
        _plausible_calib(got)
    record("fuzz_examples")


@FUZZ
@given(data=st.data())
def test_calib_refuses_damaged_files(valid, work, data):
    p = work / "calib.txt"
    p.write_bytes(data.draw(st.one_of(damaged((valid["dir"] / "calib.txt").read_bytes()), st.binary(max_size=256))))
    got = _refused(read_calib_cam_to_cam, p)
    if got is not None:
        _plausible_calib(got)
    record("fuzz_examples")


# -- the TF checkpoint index ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def bundle(tmp_path_factory) -> dict:
    from distill.teachers.tfbundle import write_bundle

    d = tmp_path_factory.mktemp("fuzz_bundle")
    rng = np.random.default_rng(1)
    tensors = {"net/conv1/kernel": rng.normal(size=(3, 3, 2, 4)).astype(np.float32),
               "net/conv1/bias": np.arange(4, dtype=np.float32), "global_step": np.int64(200000)}
    write_bundle(d / "ckpt", tensors)
    return {"dir": d, "index": (d / "ckpt.index").read_bytes(), "tensors": _read_bundle(d / "ckpt")}


def _read_bundle(prefix: Path) -> dict:
    from distill.teachers.tfbundle import BundleReader

    r = BundleReader(prefix)
    return {n: r.get(n) for n in r.names()}


def _bundle_case(bundle, work, index: bytes) -> dict | None:
    """The tensors of the checkpoint whose index is ``index``, or None when refused naming one of its files (the
    index, or the data shard it names: a damaged header can name another shard count)."""
    shutil.copy(bundle["dir"] / "ckpt.data-00000-of-00001", work / "ckpt.data-00000-of-00001")
    (work / "ckpt.index").write_bytes(index)
    try:
        return _read_bundle(work / "ckpt")
    except DataError as e:
        assert e.path.parent == work and e.path.name.startswith("ckpt."), e.path
        return None


@FUZZ
@given(data=st.data())
def test_checkpoint_index_refuses_damage(bundle, work, data):
    index = data.draw(st.one_of(st.binary(max_size=256), damaged(bundle["index"])))
    got = _bundle_case(bundle, work, index)
    assert got is None or _same(got, bundle["tensors"])
    record("fuzz_examples")


def _entry(**kw) -> bytes:
    from distill.teachers.tfbundle.crc import crc32c, mask
    from distill.teachers.tfbundle.proto import Entry, encode_entry

    return encode_entry(Entry(crc32c=mask(crc32c(b"")), **kw))


@FUZZ
@given(header=st.binary(max_size=24), entries=st.lists(st.tuples(st.binary(min_size=1, max_size=8),
                                                                 st.binary(max_size=48)), max_size=4))
@example(header=b"\x18\x01", entries=[])  # version as a varint: was TypeError
@example(header=b"\x08\x01\x1a\x02\x08\x01", entries=[(b"w", b"\x10\x01")])  # shape as a varint: was TypeError
@example(header=b"\x08\x01\x1a\x02\x08\x01",  # 2^64 elements in 0 bytes: np.prod wrapped to 0, was ValueError
         entries=[(b"w", _entry(dtype=1, shape=(1 << 32, 1 << 32), size=0))])
def test_checkpoint_index_refuses_well_formed_tables_of_garbage(bundle, work, header, entries):
    """A valid sstable (good block CRCs) whose header and entries are arbitrary protobuf bytes."""
    from distill.teachers.tfbundle.sstable import build_table

    items = [(b"", header), *sorted({k: v for k, v in entries}.items())]
    got = _bundle_case(bundle, work, build_table(items))
    assert got is None or all(isinstance(v, np.ndarray) for v in got.values())
    record("fuzz_examples")


# -- shards and the Parquet manifest ------------------------------------------------------------------------------


def _labels(rng) -> Labels:
    d1 = rng.uniform(0, 60, (H, W)).astype(np.float32)
    v = rng.random((H, W)) > 0.3
    return Labels(d1=d1, d2=d1 * 0.9, flow=rng.uniform(-9, 9, (H, W, 2)).astype(np.float32),
                  valid={"d1": v, "d2": v, "flow": ~v}, confidence={"d1": rng.random((H, W)).astype(np.float32)},
                  extras={"noc_d1": v})


def _label_set(root: Path, legacy: bool = False) -> Path:
    """A LABELS folder of one 2-sample shard (with images) and its rows (with the quant column generate writes)."""
    from distill.generate.worker import label_stats
    from distill.labels import shard

    rng = np.random.default_rng(2)
    entries = [ShardEntry(f"kitti15/multiview/000000_0{k}", _labels(rng),
                          {i: rng.integers(0, 256, (H, W, 3), dtype=np.uint8) for i in ("l1", "r1", "l2", "r2")})
               for k in range(2)]
    rel = "shards/multiview/s.h5"
    libver = shard.LIBVER
    shard.LIBVER = ("earliest", "v110") if legacy else libver  # the format of shards written before checksums
    try:
        info = write_shard(root / rel, entries)
    finally:
        shard.LIBVER = libver
    rows = [{"sample_id": e.sample_id, "split": "multiview", "seq": 0, "t": k, "source": "det", "status": "ok",
             "shard": rel, "shard_index": k, "quant": label_stats(e.labels)["quant"]} for k, e in enumerate(entries)]
    m = Manifest(root)
    m.commit(rows, {"shard": rel, "sha256": info.sha256, "bytes": info.bytes, "samples": 2, "codec": info.codec})
    m.compact()
    return root


def _everything(store: LabelStore) -> dict:
    return {sid: (store.read(sid).arrays(), store.read_images(sid)) for sid in store.ids()}


@pytest.fixture(scope="module")
def label_sets(tmp_path_factory) -> dict:
    out = {}
    for legacy in (False, True):
        root = _label_set(tmp_path_factory.mktemp("fuzz_labels"), legacy)
        store = LabelStore(root)
        out[legacy] = {"root": root, "shard": (root / "shards/multiview/s.h5").read_bytes(), "ref": _everything(store)}
        store.close()
    return out


def _damaged_copy(src: Path, dst: Path, rel: str, data: bytes) -> Path:
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    (dst / rel).write_bytes(data)
    return dst


@FUZZ
@given(data=st.data(), legacy=st.booleans())
def test_label_store_refuses_damaged_shards(label_sets, work, data, legacy):
    """What training reads: every damage to a shard, of either format, is a DataError naming it or no change."""
    case = label_sets[legacy]
    rel = "shards/multiview/s.h5"
    root = _damaged_copy(case["root"], work / "labels", rel, data.draw(damaged(case["shard"])))
    store = LabelStore(root)
    try:
        got = _refused(lambda _: _everything(store), root / rel)
    finally:
        store.close()
    assert got is None or _same(got, case["ref"])
    record("fuzz_examples")


@FUZZ
@given(data=st.data())
def test_raw_shard_readers_refuse_damage(label_sets, work, data):
    """open_shard / read_labels / read_images / verify_shard on a damaged (or arbitrary) file, no manifest: HDF5's
    own checksums and the array-table checks refuse it, or it reads back unchanged."""
    case = label_sets[False]
    p = work / "s.h5"
    p.write_bytes(data.draw(st.one_of(damaged(case["shard"]), st.binary(max_size=512))))
    ids, problems = verify_shard(p)
    assert all(str(p) in x for x in problems)
    ref = list(case["ref"].items())

    def read(path):
        with open_shard(path) as f:
            return {sid: (read_labels(f, k, sid).arrays(), read_images(f, k, sid)) for k, (sid, _) in enumerate(ref)}

    got = _refused(read, p)
    assert got is None or _same(got, case["ref"])
    assert got is None or not problems
    record("fuzz_examples")


@pytest.fixture(scope="module")
def manifest_table(label_sets) -> dict:
    root = label_sets[False]["root"]
    gen = json.loads((root / "manifest" / "CURRENT").read_text())["generation"]
    rel = f"manifest/samples-{gen}.parquet"
    return {"root": root, "rel": rel, "bytes": (root / rel).read_bytes(), "ref": Manifest(root).read()}


@FUZZ
@given(data=st.data())
def test_manifest_refuses_damaged_parquet(manifest_table, work, data):
    t = manifest_table
    raw = data.draw(st.one_of(damaged(t["bytes"]), st.binary(max_size=512)))
    root = _damaged_copy(t["root"], work / "labels", t["rel"], raw)
    got = _refused(lambda _: Manifest(root).read(), root / t["rel"])
    assert got is None or (got[0].equals(t["ref"][0]) and got[1].equals(t["ref"][1]))
    record("fuzz_examples")


# Damage that a well-formed table (good page checksums) can carry and the reader must refuse: a column missing, a
# key column empty, a number column holding text, a schema version this distill does not read.
_TABLE_DAMAGE = st.one_of(
    st.tuples(st.sampled_from(["sample_id", "status", "committed_at", "shard", "shard_index", "inputs", "quant"]),
              st.just("drop")),
    st.tuples(st.sampled_from(["sample_id", "status", "committed_at", "shard", "shard_index"]), st.just("null")),
    st.tuples(st.sampled_from(["committed_at", "shard_index", "seq", "t"]), st.just("text")),
    st.tuples(st.just(""), st.sampled_from([b"9", b"x", b"", b"-3"])),
)


@FUZZ
@given(damage=_TABLE_DAMAGE)
def test_manifest_refuses_well_formed_tables_of_the_wrong_shape(manifest_table, work, damage):
    import pyarrow as pa
    import pyarrow.parquet as pq

    t = manifest_table
    root = _damaged_copy(t["root"], work / "labels", t["rel"], t["bytes"])
    table = pq.read_table(root / t["rel"])
    column, how = damage
    meta = dict(table.schema.metadata or {})
    if column:
        i = table.schema.get_field_index(column)
        if how == "drop":
            table = table.remove_column(i)
        else:
            kind = table.schema.field(i).type
            table = table.set_column(i, column, pa.nulls(table.num_rows, kind) if how == "null"
                                     else pa.array(["§"] * table.num_rows))
    else:
        meta[b"distill_schema_version"] = how
    pq.write_table(table.replace_schema_metadata(meta), root / t["rel"])
    assert _refused(lambda _: Manifest(root).read(), root / t["rel"]) is None
    record("fuzz_examples")


def test_parser_count():
    """The readers above, for the figures: 4 PNG kinds, PFM, .flo, calibration, checkpoint index, shard, Parquet."""
    record("fuzz_parsers", 10)
