"""KITTI PNG, PFM, .flo and calib codecs on the real samples, generated files of every KITTI size, and pitfalls."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from distill.labels import kitti_png as kp
from distill.labels.calib import Calib, format_calib_cam_to_cam, read_calib_cam_to_cam
from distill.labels.errors import DataError
from distill.labels.flo import read_flo, write_flo
from distill.labels.pfm import read_pfm, write_pfm
from tests.conftest import KITTI_A, SCENEFLOW

KITTI_SIZES = [(1242, 375), (1224, 370), (1238, 374), (1226, 370), (1241, 376)]  # (W, H)
MANIFESTS = Path(__file__).resolve().parents[2] / "manifests"


def _kind(path: Path) -> str:
    parts = path.relative_to(KITTI_A).parts
    folder = parts[-2]
    if folder.startswith("image_"):
        return "image"
    if folder.startswith("disp"):
        return "disp"
    if folder.startswith("flow"):
        return "flow"
    assert folder.startswith("obj_map"), path
    return "obj_map"


KITTI_PNGS = sorted(KITTI_A.rglob("*.png"))
PFMS = sorted(SCENEFLOW.rglob("*.pfm"))
PFM_SHAPE = (128, 192)  # H, W: the samples are 192×128 crops of 960×540 frames (tests/data/README.md)


def test_samples_present():
    # 8 images, 12 GT maps, 2 synthetic obj_maps and 6 predicted maps; 4 FlyingThings3D disparities
    assert len(KITTI_PNGS) == 28 and len(PFMS) == 4


def _raw(path: Path) -> np.ndarray:
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert raw is not None, path
    return raw


READ = {"disp": kp.read_disp_png, "flow": kp.read_flow_png, "obj_map": kp.read_obj_map, "image": kp.read_image}
WRITE = {"disp": kp.write_disp_png, "flow": kp.write_flow_png, "obj_map": kp.write_obj_map, "image": kp.write_image}


@pytest.mark.parametrize("path", KITTI_PNGS, ids=lambda p: str(p.relative_to(KITTI_A)))
def test_kitti_png_round_trip(path, tmp_path):
    """decode -> encode gives back the raw array; write -> read gives back the decoded values; pixel-exact."""
    kind, raw = _kind(path), _raw(path)
    value = READ[kind](path)
    if kind == "disp":
        assert np.array_equal(kp.encode_disp(*value), raw)
    elif kind == "flow":
        assert np.array_equal(kp.encode_flow(*value), raw)
    elif kind == "image":
        assert np.array_equal(value, raw[..., ::-1])  # RGB out, OpenCV reads BGR
    else:
        assert np.array_equal(value, raw)
    out = tmp_path / "x.png"
    WRITE[kind](out, *value) if isinstance(value, tuple) else WRITE[kind](out, value)
    assert np.array_equal(_raw(out), raw)
    again = READ[kind](out)
    for a, b in zip(again if isinstance(again, tuple) else (again,), value if isinstance(value, tuple) else (value,),
                    strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert kp.png_size(path) == (raw.shape[1], raw.shape[0]) == kp.png_info(path)[:2]


# ---- STATS.md: parse the table, recompute every statistic, compare to the printed decimals ----

ROW = re.compile(r"^\|\s*(A/\S+)\s*\|\s*(\d+)x(\d+)\s*\|\s*([a-z0-9]+(?: x3)?)\s*\|\s*(.+?)\s*\|$")


def _stats_rows() -> list[tuple[str, int, int, str, str]]:
    text = (KITTI_A.parent / "STATS.md").read_text()
    rows = [m.groups() for line in text.splitlines() if (m := ROW.match(line.strip()))]
    return [(p, int(w), int(h), dt, st) for p, w, h, dt, st in rows]


def _fmt_range(lo: float, hi: float, decimals: int) -> str:
    return f"{lo:.{decimals}f}–{hi:.{decimals}f}"


def _recompute(path: Path, printed: str) -> str:
    """The stats text of STATS.md recomputed from our decoders, in the printed format."""
    kind = _kind(path)
    if kind == "disp":
        d, valid = kp.read_disp_png(path)
        return f"valid {100 * valid.mean():.1f}%, d={_fmt_range(d[valid].min(), d[valid].max(), 2)} px"
    if kind == "flow":
        f, valid = kp.read_flow_png(path)
        u, v = f[..., 0][valid], f[..., 1][valid]
        mag = np.sqrt(u.astype(np.float64) ** 2 + v.astype(np.float64) ** 2).max()
        return (f"valid {100 * valid.mean():.1f}%, u={_fmt_range(u.min(), u.max(), 1)}, "
                f"v={_fmt_range(v.min(), v.max(), 1)}, max|f|={mag:.1f}")
    if kind == "image":
        img = kp.read_image(path)
        return f"uint8 RGB, range {img.min()}–{img.max()}"
    obj = kp.read_obj_map(path)
    vals = np.unique(obj)
    text = f"values [{', '.join(str(int(v)) for v in vals)}]"
    if printed.startswith("synthetic"):
        text = f"synthetic obj_map {text}, fg {100 * (obj > 0).mean():.1f}%"
    return text


def test_stats_table_parsed():
    rows = _stats_rows()
    assert len(rows) == 30  # 28 files + the two obj_map rows of the second table
    assert {r[0] for r in rows} == {f"A/{p.relative_to(KITTI_A)}" for p in KITTI_PNGS}


@pytest.mark.parametrize("row", _stats_rows(), ids=lambda r: r[0] + r[4][:9])
def test_decoded_stats_equal_stats_md(row):
    rel, w, h, dtype, printed = row
    path = KITTI_A.parent / rel
    raw = _raw(path)
    assert (raw.shape[1], raw.shape[0]) == (w, h)
    want_dtype, _, x3 = dtype.partition(" ")
    assert raw.dtype == np.dtype(want_dtype) and (raw.ndim == 3) == (x3 == "x3")
    assert _recompute(path, printed) == printed


# ---- the five KITTI sizes, every codec ----

@pytest.mark.parametrize(("w", "h"), KITTI_SIZES)
def test_every_codec_at_every_kitti_size(w, h, tmp_path):
    rng = np.random.default_rng(w * h)
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    kp.write_image(tmp_path / "i.png", img)
    assert np.array_equal(kp.read_image(tmp_path / "i.png"), img)
    # Values on the codecs' grids (1/256 px, 1/64 px) round-trip exactly.
    disp = rng.integers(1, 256 * 200, (h, w)).astype(np.float32) / 256
    dvalid = rng.random((h, w)) > 0.3
    kp.write_disp_png(tmp_path / "d.png", disp, dvalid)
    d2, v2 = kp.read_disp_png(tmp_path / "d.png")
    assert np.array_equal(v2, dvalid) and np.array_equal(d2[dvalid], disp[dvalid]) and (d2[~dvalid] == 0).all()
    flow = rng.integers(-64 * 500, 64 * 500, (h, w, 2)).astype(np.float32) / 64
    fvalid = rng.random((h, w)) > 0.5
    kp.write_flow_png(tmp_path / "f.png", flow, fvalid)
    f2, fv2 = kp.read_flow_png(tmp_path / "f.png")
    assert np.array_equal(fv2, fvalid) and np.array_equal(f2[fvalid], flow[fvalid])
    obj = rng.integers(0, 5, (h, w), dtype=np.uint8)
    kp.write_obj_map(tmp_path / "o.png", obj)
    assert np.array_equal(kp.read_obj_map(tmp_path / "o.png"), obj)
    for name, info in (("i", (8, "RGB")), ("d", (16, "gray")), ("f", (16, "RGB")), ("o", (8, "gray"))):
        assert kp.png_info(tmp_path / f"{name}.png") == (w, h, *info)
    pfm = rng.standard_normal((h, w, 3)).astype(np.float32)
    write_pfm(tmp_path / "p.pfm", pfm)
    assert np.array_equal(read_pfm(tmp_path / "p.pfm"), pfm)
    write_flo(tmp_path / "f.flo", flow)
    assert np.array_equal(read_flo(tmp_path / "f.flo"), flow)


# ---- pitfalls ----

def test_flow_16_bit_values_survive(kitti_a):
    """Pillow opens 16-bit RGB as 8-bit: a lossy reader would cap raw values at 255 and break u, v."""
    path = kitti_a / "training/flow_occ/000003_10.png"
    flow, valid = kp.read_flow_png(path)
    raw = kp.encode_flow(flow, valid)
    assert raw.max() > 255 and raw[..., 2][valid].min() > 255  # u ~ 32768 + 64·u
    assert np.isclose(flow[..., 0][valid].max(), 85.5, atol=0.05)
    assert valid.sum() == np.count_nonzero(_raw(path)[..., 0])


def test_no_pillow_in_manifests():
    offenders = []
    for py in sorted(MANIFESTS.rglob("*.py")):
        for node in ast.walk(ast.parse(py.read_text(), str(py))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [f"{py.name}: {n}" for n in names if n.split(".")[0] in ("PIL", "imageio")]
    assert offenders == []


def test_disparity_writer_never_writes_valid_as_zero(tmp_path):
    d = np.array([[0.0, 1e-4, 0.5 / 256, 1 / 256, 2.7, np.nan, -1.0, 300.0]], np.float32)
    enc = kp.encode_disp(d)
    assert enc.tolist() == [[1, 1, 1, 1, 691, 0, 0, 65535]]  # io_disp.h: max(d·256, 1), truncated
    enc = kp.encode_disp(d, np.array([[True, True, False, True, True, True, True, True]]))
    assert enc.tolist() == [[1, 1, 0, 1, 691, 0, 1, 65535]]  # explicit valid: even a negative value stays valid
    kp.write_disp_png(tmp_path / "d.png", d[:, :5])
    back, valid = kp.read_disp_png(tmp_path / "d.png")
    assert valid.all() and back[0, 0] == np.float32(1 / 256)


def test_flow_validity_from_b_channel_only(tmp_path):
    # BGR order on disk: B = valid, G = v, R = u. Official GT stores 32768 (zero flow) where invalid.
    raw = np.array([[[0, 32768, 32768], [1, 32768, 32768], [0, 40000, 100], [7, 0, 65535]]], np.uint16)
    cv2.imwrite(str(tmp_path / "f.png"), raw)
    flow, valid = kp.read_flow_png(tmp_path / "f.png")
    assert valid.tolist() == [[False, True, False, True]]
    assert flow[0, 1].tolist() == [0.0, 0.0] and flow[0, 3].tolist() == [(65535 - 32768) / 64, -512.0]
    want = raw.copy()
    want[..., 0] = want[..., 0] > 0  # the writer stores valid as B = 1
    assert np.array_equal(kp.encode_flow(flow, valid), want)


def test_official_flow_invalid_pixels_store_32768(kitti_a):
    raw = _raw(kitti_a / "training/flow_noc/000002_10.png")
    inv = raw[..., 0] == 0
    assert inv.any() and (raw[..., 1][inv] == 32768).all() and (raw[..., 2][inv] == 32768).all()
    _, valid = kp.read_flow_png(kitti_a / "training/flow_noc/000002_10.png")
    assert np.array_equal(valid, ~inv)


@pytest.mark.parametrize(("data", "problem"), [
    (b"", "empty"), (b"GIF89a" + bytes(40), "not a PNG"), (b"\x89PNG\r\n\x1a\n" + bytes(10), "not a PNG")])
def test_png_bad_files(tmp_path, data, problem):
    p = tmp_path / "bad.png"
    p.write_bytes(data)
    for fn in (kp.read_image, kp.read_disp_png, kp.png_info):
        with pytest.raises(DataError, match=problem) as e:
            fn(p)
        assert e.value.path == p


def test_png_truncated(tmp_path):
    kp.write_disp_png(tmp_path / "d.png", np.random.default_rng(0).random((40, 60)) * 50 + 1)
    data = (tmp_path / "d.png").read_bytes()
    (tmp_path / "t.png").write_bytes(data[: len(data) - 30])
    for fn in (kp.read_disp_png, kp.png_info):
        with pytest.raises(DataError, match="truncated"):
            fn(tmp_path / "t.png")
    with pytest.raises(DataError, match="16-bit"):
        kp.write_obj_map(tmp_path / "o.png", np.zeros((4, 5), np.uint8))  # 8-bit gray is not a disparity map
        kp.read_disp_png(tmp_path / "o.png")


# ---- PFM ----

def _independent_pfm(path: Path) -> np.ndarray:
    """A second, minimal PFM parser (header tokens, then flipud of the body) to check read_pfm against."""
    data = path.read_bytes()
    lines = data.split(b"\n", 3)
    kind, (w, h), scale = lines[0].strip(), map(int, lines[1].split()), float(lines[2])
    ch = 3 if kind == b"PF" else 1
    arr = np.frombuffer(lines[3][: w * h * ch * 4], "<f4" if scale < 0 else ">f4").reshape(h, w, ch)
    return np.flipud(arr)[..., 0] if ch == 1 else np.flipud(arr)


@pytest.mark.parametrize("path", PFMS, ids=lambda p: str(p.relative_to(SCENEFLOW)))
def test_real_pfm_round_trip(path, tmp_path):
    a = read_pfm(path)
    assert a.shape == PFM_SHAPE and a.dtype == np.float32 and np.isfinite(a).all()
    assert np.array_equal(a, _independent_pfm(path))
    # FlyingThings3D full release: positive disparity; the DispNet subset (CamLiFlow): negative.
    assert (a < 0).all() if "camliflow" in str(path) else (a > 0).all()
    for little in (True, False):
        write_pfm(tmp_path / "x.pfm", a, little_endian=little)
        assert np.array_equal(read_pfm(tmp_path / "x.pfm"), a)
        assert (tmp_path / "x.pfm").read_bytes().split(b"\n")[2] == (b"-1.0" if little else b"1.0")


@pytest.mark.parametrize("header", ["Pf \n{w} {h} \n-1.0\n", "Pf\n{w} {h}\n-1.000000\n", "Pf\n{w} {h} -1\n",
                                    "PF \n{w} {h} \n1.0\n", "PF\n{w} {h}\n2.5\n", "PF\n{w} {h}\n-0.5\n"])
def test_pfm_header_spellings_and_bottom_up_rows(header, tmp_path):
    w, h = 5, 3
    ch = 3 if header.startswith("PF") else 1
    known = (np.arange(h * w * ch, dtype=np.float32) + 100 * np.repeat(np.arange(h), w * ch)).reshape(h, w, ch)
    little = "-" in header.split("\n")[-2] or header.endswith(" -1\n")
    body = known[::-1].astype("<f4" if little else ">f4").tobytes()  # the file's first row is the image's last
    (tmp_path / "k.pfm").write_bytes(header.format(w=w, h=h).encode() + body)
    a = read_pfm(tmp_path / "k.pfm")
    want = known[..., 0] if ch == 1 else known
    assert np.array_equal(a, want) and a[0].min() < 100 <= a[-1].min()  # top row first after reading


def test_pfm_bad_files(tmp_path):
    (tmp_path / "a.pfm").write_bytes(b"P6\n2 2\n255\n" + bytes(12))
    with pytest.raises(DataError, match="not a PFM"):
        read_pfm(tmp_path / "a.pfm")
    (tmp_path / "b.pfm").write_bytes(b"Pf\n4 4\n-1.0\n" + bytes(20))
    with pytest.raises(DataError, match="truncated"):
        read_pfm(tmp_path / "b.pfm")
    with pytest.raises(DataError, match="H×W or H×W×3"):
        write_pfm(tmp_path / "c.pfm", np.zeros((2, 2, 2), np.float32))


# ---- .flo and calib ----

def test_flo_round_trip_and_layout(tmp_path):
    flow = np.random.default_rng(3).standard_normal((7, 11, 2)).astype(np.float32) * 40
    write_flo(tmp_path / "f.flo", flow)
    data = (tmp_path / "f.flo").read_bytes()
    assert data[:4] == b"PIEH" and np.frombuffer(data[4:12], "<i4").tolist() == [11, 7] and len(data) == 12 + 7 * 11 * 8
    assert np.array_equal(np.frombuffer(data[12:], "<f4").reshape(7, 11, 2), flow)
    assert np.array_equal(read_flo(tmp_path / "f.flo"), flow)
    (tmp_path / "t.flo").write_bytes(data[:-8])
    with pytest.raises(DataError, match="truncated"):
        read_flo(tmp_path / "t.flo")
    (tmp_path / "m.flo").write_bytes(b"XXXX" + data[4:])
    with pytest.raises(DataError, match="magic"):
        read_flo(tmp_path / "m.flo")


def test_calib_real_file(kitti_a):
    c = read_calib_cam_to_cam(kitti_a / "training/calib_cam_to_cam/000002.txt")
    assert c.fx == pytest.approx(721.5377, abs=1e-4) and c.fy == pytest.approx(721.5377, abs=1e-4)
    assert (round(c.cx, 4), round(c.cy, 4)) == (609.5593, 172.854)
    assert round(c.baseline, 4) == 0.5327 and c.size == (1242, 375)
    assert c.depth(np.array([c.fx * c.baseline, 0.0])).tolist() == [pytest.approx(1.0), np.inf]


def test_calib_format_round_trip(tmp_path):
    c = Calib(fx=707.0493, fy=707.0493, cx=604.0814, cy=180.5066, baseline=0.5372, size=(1226, 370))
    (tmp_path / "c.txt").write_text(format_calib_cam_to_cam(c))
    back = read_calib_cam_to_cam(tmp_path / "c.txt")
    assert back.size == c.size
    for k in ("fx", "fy", "cx", "cy", "baseline"):
        assert getattr(back, k) == pytest.approx(getattr(c, k), rel=1e-6)
    (tmp_path / "bad.txt").write_text("P_rect_02: 1 2 3\n")
    with pytest.raises(DataError, match="P_rect_02"):
        read_calib_cam_to_cam(tmp_path / "bad.txt")


def test_png_corrupt_data_with_intact_ends(tmp_path):
    kp.write_disp_png(tmp_path / "d.png", np.random.default_rng(0).random((40, 60)) * 50 + 1)
    b = bytearray((tmp_path / "d.png").read_bytes())
    for i in range(60, len(b) - 20):  # scramble IDAT, keep signature, IHDR and IEND
        b[i] ^= 0x5A
    (tmp_path / "c.png").write_bytes(bytes(b))
    assert kp.png_info(tmp_path / "c.png")[:2] == (60, 40)  # headers cannot tell...
    with pytest.raises(DataError, match="could not be decoded"):  # ...the decoder does
        kp.read_disp_png(tmp_path / "c.png")


def _header_only_png(path: Path, w: int, h: int, depth: int, colour_type: int) -> Path:
    """A PNG signature, an IHDR chunk and IEND: what png_info reads (no pixel data)."""
    import struct
    import zlib

    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour_type, 0, 0, 0)
    chunk = struct.pack(">I", 13) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    path.write_bytes(kp.PNG_MAGIC + chunk + kp.PNG_IEND)
    return path


@pytest.mark.parametrize("colour_type, name", [(0, "gray"), (2, "RGB"), (3, "palette"), (4, "gray+alpha"),
                                               (6, "RGBA")])
def test_png_info_names_every_colour_type(tmp_path, colour_type, name):
    path = _header_only_png(tmp_path / "h.png", 5, 3, 8, colour_type)
    assert kp.png_info(path) == (5, 3, 8, name)


def test_claimed_size_bound_counts_gray_alpha_as_two_channels(tmp_path):
    """raw bytes = h · (1 + ⌈w · channels · depth / 8⌉) against 1032 · file size + 4096: 719² gray+alpha pixels
    (1,034,641 raw bytes) fit a 1000-byte file (bound 1,036,096), 720² (1,037,520) do not."""
    p = tmp_path / "x.png"
    kp._check_claimed_size(p, 719, 719, 8, "gray+alpha", 1000)
    with pytest.raises(DataError, match="more than its 1000 bytes"):
        kp._check_claimed_size(p, 720, 720, 8, "gray+alpha", 1000)


def test_a_header_claiming_more_pixels_than_the_file_holds_is_refused_before_decoding(tmp_path):
    path = _header_only_png(tmp_path / "forged.png", 100_000, 100_000, 16, 0)
    with pytest.raises(DataError, match="claims 100000x100000 pixels, more than its"):
        kp._read_png(path)
