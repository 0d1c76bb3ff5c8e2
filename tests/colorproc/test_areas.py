"""Area means (colorproc.areas): against numpy's exact block means, small and large cells, edges."""

import numpy as np

from colorproc.areas import area_mean, block_mean


def test_area_means_equal_the_exact_block_means_for_small_and_large_cells():
    rng = np.random.default_rng(0)
    img = rng.random((384, 384, 5)).astype(np.float32)  # five channels: two OpenCV calls
    for cell in (2, 8, 16, 32, 384):
        n = 384 // cell
        exact = img.astype(np.float64).reshape(n, cell, n, cell, 5).mean(axis=(1, 3))
        got = area_mean(img, n, n)
        assert got.dtype == np.float32 and got.shape == (n, n, 5)
        np.testing.assert_allclose(got, exact, atol=4e-7 if cell <= 16 else 1e-7)
    grey = area_mean(img[..., 0].astype(np.float64), 3, 5)
    assert grey.shape == (3, 5) and grey.dtype == np.float64


def test_block_means_take_the_edge_for_blocks_cut_by_it():
    img = np.arange(5 * 7, dtype=np.float64).reshape(5, 7)
    out = block_mean(img, 2)
    padded = np.pad(img, ((0, 1), (0, 1)), mode="edge")
    np.testing.assert_allclose(out, padded.reshape(3, 2, 4, 2).mean(axis=(1, 3)))
    assert block_mean(img, 1) is img
