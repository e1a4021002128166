import numpy as np

from distill.training.augment import Augment, augment, augment_sample, pad_reflect, stack, unstack, zoom


def _x(h=40, w=60):
    r = np.random.default_rng(0)
    imgs = {k: r.integers(0, 255, (h, w, 3), dtype=np.uint8) for k in ("l1", "r1", "l2", "r2")}
    m = np.ones((h, w), bool)
    m[:5] = False
    flow = np.dstack([np.full((h, w), 2.0, np.float32), np.full((h, w), -1.0, np.float32)])
    return stack(imgs, np.full((h, w), 8.0, np.float32), np.full((h, w), 6.0, np.float32), flow, m, m, m)


def test_zoom_rescales_disparity_and_flow_and_keeps_size():
    x = _x()
    cfg = Augment(zoom_p=1.0, zoom=(1.5, 1.5))
    z = zoom(x, cfg, np.random.default_rng(0))
    assert z.shape == x.shape
    p = unstack(z)
    ok = p["valid_d1"]
    inner = ok & (np.arange(40)[:, None] > 10)  # away from the invalid band (AREA averages zeros in there)
    assert np.allclose(p["d1"][inner], 8.0 * 90 / 60) and np.allclose(p["d2"][inner], 6.0 * 1.5)
    assert np.allclose(p["flow"][inner][:, 0], 3.0) and np.allclose(p["flow"][inner][:, 1], -1.5)


def test_pad_reflect_is_centred_and_mirrors_gt():
    x = _x(6, 10)
    y = pad_reflect(x, (14, 9))
    assert y.shape[:2] == (9, 14)
    assert np.array_equal(y[1, 2:12], x[0]) and np.array_equal(y[0, 2:12], x[1])  # top pad 1, reflect (no edge)


def test_colour_touches_images_only_and_is_deterministic():
    x = _x()
    cfg = Augment(pad_to=(64, 32), crop=(64, 32), color_p=1.0, zoom_p=0.0)
    a = augment(x, cfg, np.random.default_rng([1, 2]))
    b = augment(x, cfg, np.random.default_rng([1, 2]))
    assert np.array_equal(a, b) and a.shape == (32, 64, 19)
    pa, pb = unstack(a), unstack(augment(x, Augment(pad_to=(64, 32), crop=(64, 32), color_p=0.0, zoom_p=0.0),
                                         np.random.default_rng([1, 2])))
    assert np.array_equal(pa["d1"], pb["d1"]) and not np.allclose(pa["l1"], pb["l1"])
    assert pa["l1"].min() >= 0 and pa["l1"].max() <= 1
    # each image draws its own factors
    assert not np.allclose(pa["l1"] / np.maximum(pb["l1"], 1e-3), pa["r1"] / np.maximum(pb["r1"], 1e-3))


def _case(r, h, w):
    imgs = {k: r.integers(0, 256, (h, w, 3), dtype=np.uint8) for k in ("l1", "r1", "l2", "r2")}
    d1, d2 = r.uniform(1, 9, (h, w)).astype(np.float32), r.uniform(1, 9, (h, w)).astype(np.float32)
    fl = r.normal(0, 3, (h, w, 2)).astype(np.float32)
    m1, m2, mf = (r.random((h, w)) > 0.3 for _ in range(3))
    return imgs, d1, d2, fl, m1, m2, mf


def _as_reference(parts):
    """augment_sample's C×H×W dict in the reference's H×W×19 float layout (images / 255)."""
    chans = [parts[k].transpose(1, 2, 0).astype(np.float32) * np.float32(1 / 255) for k in ("l1", "r1", "l2", "r2")]
    chans += [parts[k].transpose(1, 2, 0) for k in ("d1", "d2", "flow")]
    chans += [parts[f"valid_{c}"].transpose(1, 2, 0).astype(np.float32) for c in ("d1", "d2", "flow")]
    return np.concatenate(chans, axis=2)


def test_fast_augment_sample_equals_the_reference_chain_without_zoom():
    """augment_sample (crop-first, uint8 colour LUTs) against augment(stack(...)) for the same rng: crop and labels
    bit-identical, images within the uint8 rounding of the colour (half a step), the rng consumed identically."""
    from distill.training.augment import augment_sample

    r = np.random.default_rng(1)
    for (h, w), cfg in [((37, 61), Augment(pad_to=(80, 48), crop=(64, 32), zoom_p=0.0)),  # pads both axes, odd sizes
                        ((20, 30), Augment(pad_to=(96, 64), crop=(64, 64), zoom_p=0.0)),  # 2 reflections
                        ((40, 70), Augment(pad_to=(64, 32), crop=(64, 32), zoom_p=0.0))]:  # no padding, crop only
        case = _case(r, h, w)
        for seed in range(12):  # covers colour on/off
            ga, gb = np.random.default_rng(seed), np.random.default_rng(seed)
            a = augment(stack(*case[:1], *case[1:]), cfg, ga)
            parts = augment_sample(*case, cfg, gb)
            b = _as_reference(parts)
            assert a.shape == b.shape and parts["l1"].dtype == np.uint8, (h, w, seed)
            assert np.array_equal(a[..., 12:], b[..., 12:]), (h, w, seed)  # labels and masks exact
            assert np.abs(a[..., :12] - b[..., :12]).max() <= 0.5 / 255 + 1e-6, (h, w, seed)
            assert ga.random() == gb.random()  # same draws: the parameters are the reference's
    # colour off: the crop itself is exact
    cfg = Augment(pad_to=(80, 48), crop=(64, 32), zoom_p=0.0, color_p=0.0)
    case = _case(r, 37, 61)
    a = augment(stack(*case), cfg, np.random.default_rng(5))
    assert np.array_equal(a, _as_reference(augment_sample(*case, cfg, np.random.default_rng(5))))


def test_fast_zoom_matches_the_reference_zoom():
    """With zoom: same s (same draws), scale within 1 px over the crop, labels rescaled by the window's ratio.

    On smooth inputs the output is the reference's within a small tolerance; constant labels come out exactly
    value × the applied ratio; AREA-zoomed sparse masks stay valid where > 0 (reference semantics)."""
    import cv2

    from distill.training.augment import augment_sample, zoom_window

    h, w = 48, 96
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    smooth = np.clip(128 + 60 * np.sin(xx / 9) * np.cos(yy / 7), 0, 255).astype(np.uint8)
    imgs = {k: np.dstack([smooth] * 3) for k in ("l1", "r1", "l2", "r2")}
    d1 = (2 + xx / 20).astype(np.float32)
    d2 = np.full((h, w), 6.0, np.float32)
    fl = np.dstack([np.full((h, w), 2.0, np.float32), np.full((h, w), -1.0, np.float32)])
    m = np.ones((h, w), bool)
    sparse = (np.add.outer(np.arange(h), np.arange(w)) % 3 == 0)  # 1/3 of pixels valid, like sparse GT
    cfg = Augment(pad_to=(w, h), crop=(w, h), color_p=0.0, zoom_p=1.0, zoom=(1.2, 1.8))
    for seed in range(6):
        ref = augment(stack(imgs, d1, d2, fl, m, m, sparse), cfg, np.random.default_rng(seed))
        parts = augment_sample(imgs, d1, d2, fl, m, m, m, cfg, np.random.default_rng(seed))
        sparse_out = augment_sample(imgs, d1, d2, fl, m, m, sparse, cfg, np.random.default_rng(seed))
        g2 = np.random.default_rng(seed)
        g2.integers(0, 1), g2.integers(0, 1), g2.random(), g2.random()
        s = g2.uniform(*cfg.zoom)
        y, x, wh, ww = zoom_window(cfg.crop, s)
        assert abs(w * w / ww - int(s * w)) <= w / ww and abs(h * h / wh - int(s * h)) <= h / wh  # same scale ±1 px
        got = _as_reference(parts)
        assert np.abs(got[..., 0] - ref[..., 0]).max() < 0.12  # smooth image: ≤ 12 % of full scale at the worst px
        assert np.abs(got[..., 0] - ref[..., 0]).mean() < 0.02
        assert np.allclose(parts["d2"], 6.0 * w / ww) and np.allclose(parts["flow"][0], 2.0 * w / ww)
        assert np.allclose(parts["flow"][1], -1.0 * h / wh)
        # the linear d1 ramp (1/20 px per px): the same mean slope as the reference (AREA steps are phase-dependent)
        slope = [np.polyfit(np.arange(w - 4), row[2:-2], 1)[0] for row in (parts["d1"][0, h // 2], ref[h // 2, :, 12])]
        assert abs(slope[0] / slope[1] - 1) < 0.01
        assert np.abs(parts["d1"][0] - ref[..., 12]).max() < 0.1
        # sparse flow mask: AREA-zoomed, valid where > 0, as the reference (compare with cv2 on the window)
        win = sparse[y:y + wh, x:x + ww].astype(np.float32)
        expect = cv2.resize(win, (w, h), interpolation=cv2.INTER_AREA) > 0
        assert np.array_equal(sparse_out["valid_flow"][0], expect) and expect.mean() > 0.5  # 1/3 valid in
        assert abs(sparse_out["valid_flow"].mean() - (ref[..., 18] > 0).mean()) < 0.05  # phase-dependent on a grid
        assert parts["valid_flow"].all()


def test_fast_augment_is_deterministic_and_keeps_the_colour_distribution():
    """Same rng key → identical arrays; over many keys colour fires with p and each image gets its own factors."""
    from distill.training.augment import augment_sample

    r = np.random.default_rng(3)
    case = _case(r, 40, 70)
    cfg = Augment(pad_to=(64, 32), crop=(64, 32), zoom_p=0.5)
    a = augment_sample(*case, cfg, np.random.default_rng([7, 1, 0, 5]))
    b = augment_sample(*case, cfg, np.random.default_rng([7, 1, 0, 5]))
    assert all(np.array_equal(a[k], b[k]) for k in a)
    plain = Augment(pad_to=(64, 32), crop=(64, 32), zoom_p=0.0, color_p=0.0)
    fired, own = 0, 0
    for seed in range(200):
        c = augment_sample(*case, Augment(pad_to=(64, 32), crop=(64, 32), zoom_p=0.0), np.random.default_rng(seed))
        p = augment_sample(*case, plain, np.random.default_rng(seed))
        if not np.array_equal(c["l1"], p["l1"]):
            fired += 1
            ratio = [c[k].astype(float).mean() / p[k].astype(float).mean() for k in ("l1", "r1")]
            own += abs(ratio[0] - ratio[1]) > 1e-3
    assert 80 <= fired <= 120 and own >= fired - 2  # p = 0.5 of 200; per-image factors


class _FakeStore:
    """read / read_images / read_sample / row like labels.store.LabelStore; images only for the ids in ``stored``."""

    def __init__(self, tmp_path, stored):
        from distill.labels.kitti_png import write_image
        from distill.labels.schema import Labels

        r = np.random.default_rng(0)
        self.imgs = {k: r.integers(0, 256, (40, 70, 3), dtype=np.uint8) for k in ("l1", "r1", "l2", "r2")}
        for k, v in self.imgs.items():
            write_image(tmp_path / f"{k}.png", v)
        m = np.ones((40, 70), bool)
        self.labels = Labels(d1=np.full((40, 70), 5.0, np.float32), d2=np.full((40, 70), 4.0, np.float32),
                             flow=np.zeros((40, 70, 2), np.float32), valid={"d1": m, "d2": m, "flow": m})
        self.stored, self.calls = set(stored), []
        self.root, self.tree = tmp_path / "labels", tmp_path  # LabelStore.root; the KITTI root the rows record

    def read(self, sid, components=None, confidence=True, extras=True):
        self.calls.append((confidence, extras))
        return self.labels

    def read_images(self, sid):
        if sid not in self.stored:
            raise KeyError(f"{sid}: shard holds no images")
        return {k: v.copy() for k, v in self.imgs.items()}

    def read_sample(self, sid, components=None, confidence=True, extras=True):
        imgs = {k: v.copy() for k, v in self.imgs.items()} if sid in self.stored else None
        return self.read(sid, components, confidence, extras), imgs

    def row(self, sid):
        """A schema-3 manifest row: image paths relative to kitti_root, their byte sizes as the tree's identity."""
        import json

        sizes = {k: [(self.tree / f"{k}.png").stat().st_size, 0] for k in ("l1", "r1", "l2", "r2")}
        return {"kitti_root": str(self.tree), "inputs": json.dumps(sizes), **{k: f"{k}.png" for k in sizes}}


def test_dataset_ships_uint8_and_the_main_process_gets_the_reference_floats(tmp_path):
    """TrainDataset items: uint8 images; images_to_float → float32 [0, 1] equal to the reference chain's values
    (no colour, no zoom: exact); labels read without confidences; 'auto' falls back to PNGs, 'shard' does not."""
    import pytest
    import torch

    from distill.training.data import StoreItem, StoreSource, TrainDataset, images_to_float

    store = _FakeStore(tmp_path, stored={"a"})
    items = [StoreItem("gt", "a"), StoreItem("gt", "b")]
    cfg = Augment(pad_to=(80, 48), crop=(64, 32), color_p=0.0, zoom_p=0.0)
    src = StoreSource({"gt": store}, items, tmp_path, "auto")
    ds = TrainDataset(src, cfg, seed=2)
    for i in (0, 1):  # "a" from the shard, "b" from the PNGs: the same pixels
        item = ds[(i, 0, 9)]
        assert item["l1"].dtype == torch.uint8 and item["valid_d1"].dtype == torch.bool
        batch = images_to_float({k: v[None] for k, v in item.items()})
        m = np.ones((40, 70), bool)
        ref = unstack(augment(stack(store.imgs, store.labels.d1, store.labels.d2, store.labels.flow, m, m, m), cfg,
                              np.random.default_rng([2, 0, 0, 9])))
        assert batch["l1"].dtype == torch.float32
        for k in ("l1", "r2", "d1", "flow"):
            assert np.array_equal(batch[k][0].numpy(), ref[k].transpose(2, 0, 1)), k
    assert store.calls and all(c == (False, False) for c in store.calls)  # no confidences, no extras
    with pytest.raises(KeyError):
        StoreSource({"gt": store}, items, tmp_path, "shard").load(1)


def test_take_equals_numpy_reflect_padding_for_every_dtype():
    from distill.training.augment import _take

    rng = np.random.default_rng(3)
    arrays = [rng.integers(0, 255, (9, 13, 3), dtype=np.uint8), rng.random((9, 13), dtype=np.float32),
              rng.random((9, 13, 2), dtype=np.float32), rng.random((9, 13)) > 0.5]
    pad = 6
    for a in arrays:
        ref = np.pad(a, ((pad, pad), (pad, pad)) + ((0, 0),) * (a.ndim - 2), mode="reflect")
        for y, x, h, w in [(0, 0, 9, 13), (-4, -6, 9, 13), (2, 3, 13, 16), (-6, 5, 21, 7), (-6, -6, 21, 25)]:
            got = _take(a, y, h, x, w)
            assert got.dtype == a.dtype and got.shape == (h, w) + a.shape[2:]
            assert np.array_equal(got, ref[y + pad:y + pad + h, x + pad:x + pad + w]), (a.dtype, y, x, h, w)


def test_augmented_labels_still_warp_the_augmented_images_onto_l1():
    """Physics, not equality with a reference: after the random crop and zoom of the training chain, warping L2 by
    the augmented flow, R1 by −D1 and R2 by (u − D2, v) must reproduce the augmented L1 about as well as the GT
    does on the un-augmented pair, and far better than the identity warp. A label shifted, flipped or scaled
    differently from its images (the misalignment that would stop a student from learning) fails here."""
    import cv2

    from distill.synth import SynthConfig
    from distill.synth.gt import pair_gt
    from distill.synth.sequence import Sequence

    s = Sequence.build(SynthConfig(sequences=1, width=320, height=128, frames=12, noise_sigma=0, illumination=0,
                                   seed=3), 0)
    (l1, r1), (l2, r2) = s.render(4), s.render(5)
    g = pair_gt(s.scene, s.faces.obj, s.rig, 4, l1, r1, l2, r2)
    imgs = {"l1": l1.image, "r1": r1.image, "l2": l2.image, "r2": r2.image}
    cfg = Augment(pad_to=(320, 128), crop=(256, 64), color_p=0.0, zoom_p=1.0)

    def warp_errors(out):
        """(flow, d1, d2) mean |warped − L1| (DN) over valid pixels whose target stays inside, and identity's."""
        l1a = out["l1"].transpose(1, 2, 0).astype(np.float32)
        h, w = l1a.shape[:2]
        xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        u, v, d1, d2 = out["flow"][0], out["flow"][1], out["d1"][0], out["d2"][0]
        res = []
        for key, mx, my, valid in (("l2", xs + u, ys + v, out["valid_flow"][0]),
                                   ("r1", xs - d1, ys, out["valid_d1"][0]),
                                   ("r2", xs + u - d2, ys + v, out["valid_d2"][0] & out["valid_flow"][0])):
            inside = valid & (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)
            img = out[key].transpose(1, 2, 0).astype(np.float32)
            warped = cv2.remap(img, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_LINEAR)
            err = np.abs(warped - l1a).mean(-1)[inside].mean()
            ident = np.abs(img - l1a).mean(-1)[inside].mean()
            res.append((float(err), float(ident), float(inside.mean())))
        return res

    # bounds (DN, 0-255): un-augmented GT warps to 0.8-1.1, crops alone to 0.6-1.5, AREA zoom blurs to 1.0-2.8
    bound = {"flow": 3.2, "d1": 2.5, "d2": 3.2}
    for seed in range(6):
        out = augment_sample(imgs, g.d1, g.d2, g.flow, g.noc_d1, g.noc_d2, g.noc_flow, cfg, np.random.default_rng(seed))
        for name, (err, ident, share) in zip(("flow", "d1", "d2"), warp_errors(out), strict=True):
            assert share > 0.3, (seed, name, share)
            assert err < bound[name] and err < 0.45 * ident, (seed, name, err, ident)
    # the check can fail: flow labels off by 1 px, D1 labels 10 % too large
    out = augment_sample(imgs, g.d1, g.d2, g.flow, g.noc_d1, g.noc_d2, g.noc_flow, cfg, np.random.default_rng(1))
    out["flow"][0] += 1.0
    out["d1"][0] *= 1.1
    (flow_err, _, _), (d1_err, _, _), _ = warp_errors(out)
    assert flow_err > bound["flow"] and d1_err > bound["d1"], (flow_err, d1_err)
