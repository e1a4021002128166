import numpy as np

from students.augment import augment, pad_reflect, stack, unstack, zoom
from students.stages import Augment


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


def test_fast_augment_sample_equals_the_reference_chain():
    """augment_sample (crop-first, colour LUTs) is bit-identical to augment(stack(...)) for the same rng."""
    from students.augment import augment_sample

    r = np.random.default_rng(1)
    for (h, w), cfg in [((37, 61), Augment(pad_to=(80, 48), crop=(64, 32))),  # pads on both axes, odd sizes
                        ((20, 30), Augment(pad_to=(96, 64), crop=(64, 64))),  # pads wider than the image: 2 reflections
                        ((40, 70), Augment(pad_to=(64, 32), crop=(64, 32)))]:  # no padding, crop only
        imgs = {k: r.integers(0, 256, (h, w, 3), dtype=np.uint8) for k in ("l1", "r1", "l2", "r2")}
        d1, d2 = r.uniform(1, 9, (h, w)).astype(np.float32), r.uniform(1, 9, (h, w)).astype(np.float32)
        fl = r.normal(0, 3, (h, w, 2)).astype(np.float32)
        m1, m2, mf = (r.random((h, w)) > 0.3 for _ in range(3))
        for seed in range(12):  # covers colour on/off and zoom on/off
            a = augment(stack(imgs, d1, d2, fl, m1, m2, mf), cfg, np.random.default_rng(seed))
            b = augment_sample(imgs, d1, d2, fl, m1, m2, mf, cfg, np.random.default_rng(seed))
            assert a.shape == b.shape and np.array_equal(a, b), (h, w, seed)
