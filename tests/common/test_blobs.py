import cv2
import numpy as np
import pytest

from common.blobs import blobs


def _images():
    rng = np.random.default_rng(3)
    for density in (0.02, 0.3, 0.55, 0.9):  # noise: many small components, merging ones, one large
        yield (rng.random((400, 700)) < density).astype(np.uint8)
    dots = np.zeros((400, 700), np.uint8)  # Braille-like discs, some touching, some cut by the border
    for _ in range(60):
        cv2.circle(dots, (int(rng.integers(-10, 710)), int(rng.integers(-10, 410))), int(rng.integers(4, 30)), 255, -1)
    yield dots
    yield np.zeros((400, 700), np.uint8)


@pytest.mark.parametrize("k", range(6))
def test_blobs_are_opencvs_default_8_connected_labelling(k):
    """Same count, labels (numbering included), stats and centroids as OpenCV's default algorithm."""
    binary = list(_images())[k]
    n, labels, stats, cents = blobs(binary)
    want = cv2.connectedComponentsWithStats(binary, connectivity=8)
    assert n == want[0] and labels.dtype == np.int32
    np.testing.assert_array_equal(labels, want[1])
    np.testing.assert_array_equal(stats, want[2])
    np.testing.assert_array_equal(cents[1:], want[3][1:])  # the background's centroid: NaN on an empty image
    if k == 0:  # 4-connected labelling would differ here: diagonal neighbours join
        assert n < cv2.connectedComponents(binary, connectivity=4)[0]
