"""tracking.patch_labels: OpenCV's labels, boxes and areas of the patches of a binary image."""

import cv2
import numpy as np
import pytest

from tracking.patch_labels import _box_stats, _box_stats_words, label_patches


def _opencv(binary):
    n, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(binary, 8, cv2.CV_32S, cv2.CCL_GRANA)
    return n, labels, stats


@pytest.mark.parametrize("share", [0.0, 0.2, 0.5, 0.8, 1.0])
def test_same_as_opencv(share):
    rng = np.random.default_rng(3)
    binary = (rng.random((53, 97)) < share).astype(np.uint8)
    n, labels, stats = label_patches(binary)
    n_cv, labels_cv, stats_cv = _opencv(binary)
    assert n == n_cv
    np.testing.assert_array_equal(labels, labels_cv)
    np.testing.assert_array_equal(stats, stats_cv)
    assert stats.dtype == np.int32


@pytest.mark.parametrize("share", [0.0, 0.05, 0.5, 1.0])
@pytest.mark.parametrize("width", [8, 96, 400])
def test_word_pass_same_as_opencv_and_the_pixel_pass(share, width):
    # widths a multiple of 8: the background is read eight pixels at a time; sparse discs and
    # noise give long background runs broken at every offset within a word
    rng = np.random.default_rng(width)
    binary = (rng.random((61, width)) < share).astype(np.uint8)
    for _ in range(6):
        cv2.circle(binary, (int(rng.integers(0, width)), int(rng.integers(0, 61))), int(rng.integers(1, 9)), 255, -1)
    n, labels, stats = label_patches(binary)
    n_cv, labels_cv, stats_cv = _opencv(binary)
    assert n == n_cv
    np.testing.assert_array_equal(stats, stats_cv)
    np.testing.assert_array_equal(_box_stats_words(labels, binary.view(np.uint64), n), _box_stats(labels, n))
    # a view that is not contiguous takes the pixel pass, with the same result
    wide = np.zeros((61, 2 * width), np.uint8)
    wide[:, ::2] = binary
    n2, labels2, stats2 = label_patches(wide[:, ::2])
    np.testing.assert_array_equal(stats2, stats_cv)


def test_boxes_and_areas_of_known_patches():
    img = np.zeros((20, 30), np.uint8)
    img[2:5, 3:9] = 1  # 3 x 6 box
    cv2.circle(img, (20, 12), 4, 1, -1)  # a disc
    img[19, 29] = 1  # one pixel in the corner
    n, labels, stats = label_patches(img)
    assert n == 4
    rows = {tuple(r[:4]): r[4] for r in stats[1:].tolist()}
    assert rows[(3, 2, 6, 3)] == 18
    assert rows[(29, 19, 1, 1)] == 1
    assert rows[(16, 8, 9, 9)] == int((img[8:17, 16:25] == 1).sum())
    assert stats[0, 4] == img.size - img.sum()


def test_rejects_other_types():
    with pytest.raises(ValueError, match="binary"):
        label_patches(np.zeros((4, 4), np.int32))


def test_paint_discs_rule_and_edges():
    from tracking.patch_labels import DISC_REACH_PX, paint_discs

    img = np.ones((40, 50), np.uint8)
    centres = np.array([[10.25, 12.5], [48.0, 3.0], [-3.0, 30.0]])  # the last two partly off the image
    paint_discs(img, centres, 6.0)
    yy, xx = np.mgrid[:40, :50]
    inside = np.zeros(img.shape, bool)
    for cx, cy in centres:
        inside |= (xx - cx) ** 2 + (yy - cy) ** 2 <= (6.0 + DISC_REACH_PX) ** 2
    np.testing.assert_array_equal(img == 0, inside)
    with pytest.raises(ValueError, match="r_px"):
        paint_discs(img, centres, -1.0)


def test_paint_discs_close_to_opencv_circle():
    from tracking.patch_labels import paint_discs

    rng = np.random.default_rng(2)
    for r in (4.0, 7.5, 14.4):
        for c in rng.uniform(20, 30, (20, 2)):
            c16 = np.rint(c * 16)
            ref = np.ones((60, 60), np.uint8)
            cv2.circle(ref, (int(c16[0]), int(c16[1])), int(round(r * 16)), 0, -1, lineType=cv2.LINE_8, shift=4)
            img = np.ones((60, 60), np.uint8)
            paint_discs(img, c16[None] / 16, round(r * 16) / 16)
            # a fifth of the rim's pixels at most differ (a radius a pixel off: all of them)
            assert (img != ref).sum() <= 0.25 * 2 * np.pi * r + 2


def test_reduced_mask_is_the_slice_or_the_nearest_resize_and_follows_the_mask_object():
    import cv2

    from tracking.patch_labels import reduced_mask

    rng = np.random.default_rng(3)
    for shape in [(801, 799), (800, 800), (37, 52)]:
        mask = (rng.random(shape) < 0.7).astype(np.uint8)
        want_slice = mask[::2, ::2][:shape[0] // 2, :shape[1] // 2]
        want_nearest = cv2.resize(mask, (shape[1] // 2, shape[0] // 2), interpolation=cv2.INTER_NEAREST)
        assert np.array_equal(reduced_mask(mask, 2, "slice"), want_slice)
        assert np.array_equal(reduced_mask(mask, 2, "nearest"), want_nearest)
        # again: the kept copy; another mask object of the same shape: its own copy
        assert np.array_equal(reduced_mask(mask, 2, "nearest"), want_nearest)
        other = 1 - mask
        assert np.array_equal(reduced_mask(other, 2, "slice"), 1 - want_slice)
