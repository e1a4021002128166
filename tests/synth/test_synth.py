"""distill.synth: the ground truth is proved by warping the rendered images, masks by their definition,
files by reading them back, and statistics against the real KITTI samples (STATS.md)."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

from distill.errors import ConfigError
from distill.labels import kitti_png
from distill.synth import GT_FOLDERS, Sequence, SynthConfig, generate_tree
from distill.synth.gt import pair_gt
from distill.synth.writer import gt_maps, lidar_mask
from tests.conftest import KITTI_A

cv2.setNumThreads(1)
TREE_CFG = SynthConfig(sequences=2, width=320, height=96, frames=21, seed=5)  # discovery wants 21 frames


def _pair(cfg: SynthConfig, seq: int = 0, t: int = 10):
    s = Sequence.build(cfg, seq)
    (l1, r1), (l2, r2) = s.render(t), s.render(t + 1)
    return s, (l1, r1, l2, r2), pair_gt(s.scene, s.faces.obj, s.rig, t, l1, r1, l2, r2)


@pytest.fixture(scope="module")
def clean():
    """A noise-free, constant-exposure pair at 640×192: photometric error = resampling error only."""
    return _pair(SynthConfig(sequences=1, width=640, height=192, frames=12, noise_sigma=0, illumination=0, seed=3))


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    return generate_tree(tmp_path_factory.mktemp("synth"), TREE_CFG)


def _warp_error(img, ref, mx, my, mask):
    warped = cv2.remap(img, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_LINEAR)
    e = np.abs(warped.astype(np.float32) - ref.astype(np.float32)).mean(axis=-1)[mask]
    return float(np.median(e)), float(e.mean())


def test_warping_by_the_gt_reproduces_l1(clean):
    _, (l1, r1, l2, r2), g = clean
    h, w = g.d1.shape
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    u, v = g.flow[..., 0], g.flow[..., 1]
    cases = {
        "L2 at p + F1": (l2.image, xs + u, ys + v, g.noc_flow),
        "R1 at (x - D1, y)": (r1.image, xs - g.d1, ys, g.noc_d1),
        "R2 at (x + u - D2, y + v)": (r2.image, xs + u - g.d2, ys + v, g.noc_d2),
    }
    for name, (img, mx, my, m) in cases.items():
        assert m.mean() > 0.3, name
        med, mean = _warp_error(img, l1.image, mx, my, m)
        base_med, base_mean = _warp_error(img, l1.image, xs, ys, m)  # identity warp: what a wrong GT gives
        print(f"{name}: median {med:.2f} mean {mean:.2f} DN (identity warp: {base_med:.2f} / {base_mean:.2f})")
        assert med <= 1.0 and mean <= 2.0, name  # 8-bit rounding + bilinear resampling of band-limited texture
        assert base_mean > 4 * mean, name
    # D2 is the t+1 disparity: D1 in its place is measurably worse where the depth changed
    changed = g.noc_d2 & (np.abs(g.d2 - g.d1) > 1.5)
    assert changed.sum() > 100
    good = _warp_error(r2.image, l1.image, xs + u - g.d2, ys + v, changed)[1]
    bad = _warp_error(r2.image, l1.image, xs + u - g.d1, ys + v, changed)[1]
    assert bad > 2 * good


def test_occ_minus_noc_is_out_of_image_or_occluded(clean):
    s, (l1, r1, l2, r2), g = clean
    h, w = g.d1.shape
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    u, v = g.flow[..., 0], g.flow[..., 1]
    cases = (("D1", r1, xs - g.d1, ys, g.noc_d1, g.occ),
             ("F1", l2, xs + u, ys + v, g.noc_flow, g.occ),
             ("D2", r2, xs + u - g.d2, ys + v, g.noc_d2, g.noc_flow))
    assert not (g.occ & (l1.face == 255)).any()  # sky has no GT
    for name, view, xt, yt, noc, base in cases:
        assert not (noc & ~g.occ).any(), name
        outside = (xt < 0) | (xt > w - 1) | (yt < 0) | (yt > h - 1)
        xi = np.clip(np.rint(xt), 0, w - 1).astype(int)
        yi = np.clip(np.rint(yt), 0, h - 1).astype(int)
        other = view.face[yi, xi] != l1.face
        # the point's own plane at that pixel (renderer's plane table) vs what the camera sees there
        big_x, big_y = s.rig.rays()
        pl = np.vstack([view.plane, np.zeros((1, 3))])[np.minimum(l1.face, len(view.plane))]
        w_own = pl[..., 0] * big_x[xi] + pl[..., 1] * big_y[yi] + pl[..., 2]
        in_front = other & (view.w[yi, xi] > 1.01 * w_own)  # something clearly closer is there
        lost = base & ~noc
        assert lost.sum() > 0, name
        assert not (noc & outside).any() and not (noc & in_front).any(), name
        assert (lost[base & outside]).all(), name  # leaving the image ⇒ not noc
        assert not (lost & ~outside & ~other).any(), name  # not noc inside ⇒ another face is seen there
        unexplained = lost & ~outside & ~in_front
        print(f"{name}: occ\\noc {lost.sum()} px, out of image {(lost & outside).sum()}, occluded "
              f"{(lost & in_front).sum()}, occluded within 1% depth {unexplained.sum()}")
        assert unexplained.sum() <= 0.03 * lost.sum(), name
    assert (g.occ == (g.occ & (g.d1 > 0) & (g.d2 > 0))).all()


def test_tree_files_round_trip(tree):
    s = Sequence.build(TREE_CFG, 1)
    frames = {fr.t: fr for fr in s.frames()}
    train, mv = tree / "data_scene_flow" / "training", tree / "data_scene_flow_multiview" / "training"
    side = tree / "synthetic_gt_multiview" / "training"
    for t in (0, 10, 11):
        assert (kitti_png.read_image(mv / "image_2" / f"000001_{t:02d}.png") == frames[t].left.image).all()
        assert (kitti_png.read_image(mv / "image_3" / f"000001_{t:02d}.png") == frames[t].right.image).all()
    for t in (10, 11):
        for cam in ("image_2", "image_3"):
            assert (train / cam / f"000001_{t}.png").read_bytes() == (mv / cam / f"000001_{t}.png").read_bytes()
    assert sorted(p.name for p in (side / "flow_occ").iterdir()) == [f"{i:06d}_{t:02d}.png" for i in (0, 1)
                                                                      for t in range(20)]
    for folder, t, keep in ((train, 10, lidar_mask(frames[10].gt, TREE_CFG)), (side, 4, None)):
        for name, (_, arr, valid) in gt_maps(frames[t].gt, keep).items():
            path = folder / name / f"000001_{t:02d}.png"
            if name == "obj_map":
                assert (kitti_png.read_obj_map(path) == arr).all()
            elif name.startswith("disp"):
                d, ok = kitti_png.read_disp_png(path)
                assert (ok == valid).all() and np.abs(d - arr)[ok].max() <= 1 / 256, name
            else:
                f, ok = kitti_png.read_flow_png(path)
                assert (ok == valid).all() and np.abs(f - arr)[ok].max() <= 1 / 64, name
    from distill.labels.calib import read_calib_cam_to_cam

    calib = read_calib_cam_to_cam(train / "calib_cam_to_cam" / "000001.txt")
    assert calib.size == (320, 96) and calib.baseline == pytest.approx(0.54)
    assert calib.fx == pytest.approx(721.5377 * 320 / 1242)


def test_discovery_lists_the_tree_without_problems(tree):
    kitti = pytest.importorskip("distill.kitti")
    d = kitti.discover(tree)
    assert not d.problems
    assert [(s.seq, s.t) for s in d.splits["training"]] == [(0, 10), (1, 10)]
    mv = d.splits["multiview"]
    assert len(mv) == 2 * 20 and all(not s.problems and s.size == (320, 96) for s in mv)
    assert all(set(s.gt) == set(GT_FOLDERS) for s in mv + d.splits["training"])


def _kitti_stats() -> dict[str, tuple[float, float]]:
    """(lo, hi) of the real samples' GT from STATS.md: disparity (all four disp folders) and max |flow|."""
    text = (KITTI_A.parent / "STATS.md").read_text() if (KITTI_A.parent / "STATS.md").is_file() else ""
    d = [tuple(map(float, m)) for m in re.findall(r"training/disp_\w+/\S+ .*?d=([\d.]+)–([\d.]+) px", text)]
    f = [float(m) for m in re.findall(r"training/flow_\w+/\S+ .*?max\|f\|=([\d.]+)", text)]
    v = [float(m) for m in re.findall(r"training/(?:disp|flow)_\w+/\S+ .*?valid ([\d.]+)%", text)]
    if not d or not f:
        return {}
    return {"disp": (min(a for a, _ in d), max(b for _, b in d)), "flow_max": (min(f), max(f)),
            "valid": (min(v) / 100, max(v) / 100)}


@pytest.mark.slow
def test_statistics_like_kitti():
    real = _kitti_stats()
    seeds = range(4) if __import__("tests.conftest").conftest.FULL else range(2)
    for seed in seeds:
        cfg = SynthConfig(sequences=1, frames=12, seed=seed)  # full KITTI size
        _, _, g = _pair(cfg)
        keep = lidar_mask(g, cfg) & g.occ
        mag = np.linalg.norm(g.flow, axis=-1)[keep]
        d = np.concatenate([g.d1[keep], g.d2[keep]])
        first_row = int(np.nonzero(keep.any(axis=1))[0][0])
        print(f"seed {seed}: valid {keep.mean():.1%}, first GT row {first_row}, disparity {d.min():.1f}–{d.max():.1f}"
              f" px, max|f| {mag.max():.1f} (p99 {np.percentile(mag, 99):.1f}) px; KITTI samples: {real}")
        assert 90 <= first_row <= 110  # KITTI: no GT above row ~100 of 375
        assert 3.0 <= d.min() <= 8.0 and 40.0 <= d.max() <= 130.0
        assert 30.0 <= mag.max() <= 200.0 and np.percentile(mag, 99) <= 160.0
        assert 0.15 <= keep.mean() <= 0.8


def test_deterministic_for_a_seed():
    cfg = SynthConfig(sequences=1, width=160, height=64, frames=12, seed=11)
    a, b = Sequence.build(cfg, 0), Sequence.build(cfg, 0)
    fa, fb = next(a.frames()), next(b.frames())
    assert (fa.left.image == fb.left.image).all() and (fa.right.image == fb.right.image).all()
    assert (fa.gt.flow == fb.gt.flow).all() and (fa.gt.noc_d2 == fb.gt.noc_d2).all()
    other = next(Sequence.build(SynthConfig(sequences=1, width=160, height=64, frames=12, seed=12), 0).frames())
    assert np.abs(other.left.image.astype(int) - fa.left.image).mean() > 5
    seq1 = next(Sequence.build(cfg, 1).frames())
    assert np.abs(seq1.left.image.astype(int) - fa.left.image).mean() > 5


def test_config_and_cli(cli, tmp_path):
    with pytest.raises(ConfigError):
        SynthConfig(frames=5)
    out = tmp_path / "t"
    args = ("synth", out, "--preset", "test", "--num-sequences", "1", "--width", "96", "--height", "48",
            "--frames", "12")
    r = cli(*args)
    assert r.code == 0, r.stderr
    assert r.stdout.strip() == str(out)
    assert len(list((out / "data_scene_flow_multiview" / "training" / "image_2").iterdir())) == 12
    r = cli(*args)
    assert r.code == 0 and "already complete" in r.stderr
    r = cli(*args, "--seed", "1")
    assert r.code == 2 and "--overwrite" in r.stderr
    assert cli("synth", tmp_path / "u", "--frames", "3").code == 2
    assert cli("synth", tmp_path / "u", "--preset", "nope").code == 2


def test_gt_matches_per_point_geometry(clean):
    """pair_gt's per-face affine shortcut against the textbook path for sampled pixels: back-project with
    the depth, to world, into the object's frame at t, out at t+1, into the t+1 left camera, project."""
    s, (l1, *_), g = clean
    rig, rng = s.rig, np.random.default_rng(0)
    ys, xs = np.nonzero(g.occ)
    pick = rng.choice(len(ys), 400, replace=False)
    r1, c1 = s.scene.ego.pose(10, 0, rig.baseline)
    r2, c2 = s.scene.ego.pose(11, 0, rig.baseline)
    for y, x in zip(ys[pick], xs[pick], strict=True):
        z = 1.0 / float(l1.w[y, x])
        p = np.array([(x - rig.cx) / rig.fx * z, (y - rig.cy) / rig.fy * z, z])
        j = int(s.faces.obj[l1.face[y, x]])
        ro1, to1 = s.scene.object_pose(j, 10)
        ro2, to2 = s.scene.object_pose(j, 11)
        local = ro1.T @ (r1.T @ p + c1 - to1)
        q = r2 @ (ro2 @ local + to2 - c2)
        u, v = rig.fx * q[0] / q[2] + rig.cx - x, rig.fy * q[1] / q[2] + rig.cy - y
        assert g.flow[y, x] == pytest.approx([u, v], abs=2e-3)
        assert g.d2[y, x] == pytest.approx(rig.fx * rig.baseline / q[2], abs=1e-3)
        assert g.d1[y, x] == pytest.approx(rig.fx * rig.baseline / z, rel=1e-5)
        assert g.obj_map[y, x] == j


def test_fast_png_encoders_equal_the_reference():
    from distill.synth import pngio

    rng = np.random.default_rng(1)
    d = rng.uniform(-5, 300, (40, 50)).astype(np.float32)
    d[0, :6] = [0.0, 1 / 512, 255.999, np.nan, np.inf, 1 / 256]
    valid = rng.random((40, 50)) < 0.7
    assert (pngio.encode_disp(d, valid) == kitti_png.encode_disp(d, valid)).all()
    f = rng.uniform(-600, 600, (40, 50, 2)).astype(np.float32)
    f[0, :5, 0] = [-1 / 64, np.nextafter(np.float32(1 / 64), np.float32(0)), -511.99, np.nan, 3.0]
    f[1, :200 // 50] = (rng.integers(-20000, 20000, (4, 2)) / 64 - 1e-6).astype(np.float32)  # just below a code
    assert (pngio.encode_flow(f, valid) == kitti_png.encode_flow(f, valid)).all()


def test_noise_pool_is_white_and_deterministic():
    from distill.synth.noise import NoisePool

    a = NoisePool(np.random.default_rng(3), 96, 320, 2.0)
    b = NoisePool(np.random.default_rng(3), 96, 320, 2.0)
    r1, r2 = np.random.default_rng(4), np.random.default_rng(4)
    n1, n2 = a.sample(r1), b.sample(r2)
    assert (n1 == n2).all()
    assert abs(float(n1.mean())) < 0.05 and float(n1.std()) == pytest.approx(2.0, rel=0.05)
    m = a.sample(r1)  # the next view: uncorrelated with the first, also at small shifts
    for dy, dx in ((0, 0), (0, 3), (1, 0), (2, 5)):
        c = np.corrcoef(n1[: 96 - dy, : 320 - dx].ravel(), m[dy:, dx:].ravel())[0, 1]
        assert abs(c) < 0.02, (dy, dx, c)
    h = n1.mean(axis=-1)  # within a view: neighbouring pixels and rows independent
    assert abs(np.corrcoef(h[:, 1:].ravel(), h[:, :-1].ravel())[0, 1]) < 0.02
    assert abs(np.corrcoef(h[1:].ravel(), h[:-1].ravel())[0, 1]) < 0.02


def test_overlapped_and_serial_frames_are_identical():
    cfg = SynthConfig(sequences=1, width=160, height=64, frames=12, seed=2)
    a, b = list(Sequence.build(cfg, 0).frames(True)), list(Sequence.build(cfg, 0).frames(False))
    assert [f.t for f in a] == list(range(12)) and a[-1].gt is None
    for x, y in zip(a, b, strict=True):
        assert (x.left.image == y.left.image).all() and (x.right.image == y.right.image).all()
        if x.gt is not None:
            assert (x.gt.flow == y.gt.flow).all() and (x.gt.noc_d2 == y.gt.noc_d2).all()
