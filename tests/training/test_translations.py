"""distill.training.translations: four views of one image whose labels are exactly the moves between them."""

from __future__ import annotations

import cv2
import numpy as np

from distill.labels.kitti_png import write_image
from distill.training.translations import Moves, TranslationSource, moved


def _image(tmp_path, seed=0, size=(96, 48)):
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (size[1] // 4, size[0] // 4, 3), dtype=np.uint8)
    img = cv2.resize(small, size, interpolation=cv2.INTER_CUBIC)  # band-limited: bilinear warps are near exact
    path = tmp_path / f"img{seed}.png"
    write_image(path, img)
    return path


def test_warping_each_view_by_its_label_gives_back_l1(tmp_path):
    src = TranslationSource([_image(tmp_path)], seed=3)
    imgs, lab = src.load(0)
    d, u, v = src.draw(0)
    assert np.all(lab.d1 == np.float32(d)) and np.all(lab.d2 == np.float32(d)) and lab.valid["flow"].all()
    assert np.allclose(lab.flow[..., 0], u) and np.allclose(lab.flow[..., 1], v)
    l1 = imgs["l1"].astype(np.float32)
    h, w = l1.shape[:2]
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    inner = np.zeros((h, w), bool)
    inner[8:-8, 16:-16] = True  # away from the replicated edges
    def error(key, mx, my):
        return np.abs(cv2.remap(imgs[key], mx, my, cv2.INTER_LINEAR).astype(np.float32) - l1)[inner].mean()

    for key, dx, dy in (("r1", -d, 0.0), ("l2", u, v), ("r2", u - d, v)):
        err, ident = error(key, xs + dx, ys + dy), error(key, xs, ys)  # two bilinear resamplings: ~2-4 DN
        assert err < 5 and err < 0.3 * ident, (key, err, ident)
        assert error(key, xs - dx, ys - dy) > 3 * err  # a label of the wrong sign is caught


def test_draws_depend_on_seed_and_index_only(tmp_path):
    paths = [_image(tmp_path, s) for s in range(3)]
    a, b = TranslationSource(paths, seed=1), TranslationSource(paths, seed=1)
    assert [a.draw(i) for i in range(3)] == [b.draw(i) for i in range(3)]
    assert len({a.draw(i) for i in range(3)}) == 3 and a.draw(0) != TranslationSource(paths, seed=2).draw(0)
    m = Moves()
    for i in range(3):
        d, u, v = a.draw(i)
        assert m.disparity[0] <= d <= m.disparity[1] and abs(u) <= m.flow_x and abs(v) <= m.flow_y
    img = np.arange(5 * 7 * 3, dtype=np.uint8).reshape(5, 7, 3)
    assert np.array_equal(moved(img, 2, 1)[:4, :5], img[1:, 2:])  # out(x, y) = in(x + 2, y + 1)
