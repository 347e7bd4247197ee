"""tracking.patch_labels: OpenCV's labels, boxes and areas of the patches of a binary image."""

import cv2
import numpy as np
import pytest

from tracking.patch_labels import label_patches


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
