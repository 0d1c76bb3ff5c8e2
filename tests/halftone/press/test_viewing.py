"""The print as the eye sees it (halftone.press.viewing): the S-CIELAB headline and the preview on
flat tints, where the screen is known to be invisible or visible at a viewing distance, and the
resolution checks."""

import numpy as np
import pytest

import colorproc as cp
from halftone.press.options import PressOptions
from halftone.press.pipeline import print_preview
from halftone.press.viewing import analysis_step, resolved_ppi

TINT = (0.55, 0.45, 0.35)  # a warm mid tone, in gamut: every plate but K carries ink


def _tint(tmp_path, name, **options):
    img = np.full((240, 240, 3), TINT, np.float32)
    report = print_preview(img, tmp_path / name, **options)
    preview = cp.read_image(tmp_path / name / "preview.png").pixels
    return report, preview[24:-24, 24:-24]


@pytest.mark.parametrize("lpi", [150, 100])
def test_a_fine_screen_is_invisible_at_300_mm_and_the_preview_shows_a_flat_tint(tmp_path, lpi):
    # 150 and 100 lpi on a 1200-dpi device, the preview at 150 ppi: 100 lpi is above the preview's
    # Nyquist rate, so a box per preview pixel folds it into a moire of about 50 lpi that S-CIELAB sees
    # (2.3 without the anti-aliasing; 0.95 with it)
    report, preview = _tint(tmp_path, f"l{lpi}", dpi=1200, lpi=lpi, ppi=150)
    assert report["color_error"]["viewing_distance_mm"] == 300.0
    assert report["color_error"]["mean"] <= 1.0, report["color_error"]
    # pixel by pixel the same print differs by 8 (150 lpi) to 15 (100 lpi): the texture itself
    assert report["color_error_per_pixel"]["mean"] > 5.0
    assert float((preview * 255).std(axis=(0, 1)).max()) < 3.5  # a flat tint looks flat
    assert report["warnings"] == []


def test_a_coarse_screen_is_visible_at_300_mm_and_not_from_far_away(tmp_path):
    near, preview = _tint(tmp_path, "near", dpi=1200, lpi=25, ppi=150)
    assert near["color_error"]["mean"] >= 3.0, near["color_error"]
    assert float((preview * 255).std(axis=(0, 1)).max()) > 20  # its dots show in the preview
    far, _ = _tint(tmp_path, "far", dpi=1200, lpi=25, ppi=150, viewing_distance_mm=3000)
    assert far["color_error"]["mean"] < near["color_error"]["mean"] / 3
    assert far["color_error"]["viewing_distance_mm"] == 3000.0


def test_a_preview_coarser_than_the_eye_resolves_is_warned_about(tmp_path):
    report, _ = _tint(tmp_path, "coarse", dpi=720, lpi=60, ppi=72)
    assert any("coarser than the eye resolves at 300 mm (138 ppi or more)" in w for w in report["warnings"])
    assert report["color_error"]["resolved_ppi"] == pytest.approx(137.2, abs=0.05)


def test_viewing_conditions_and_the_analysis_grid():
    assert resolved_ppi(300) == pytest.approx(137.2, abs=0.05)
    assert resolved_ppi(600) == pytest.approx(resolved_ppi(300) / 2)
    assert analysis_step(150, 300) == 1  # 30.9 samples a degree
    assert analysis_step(300, 300) == 2 and analysis_step(600, 300) == 4
    assert analysis_step(150, 1000) == 2  # a poster seen from a metre: 103 samples a degree
    for bad in (0, 10, -300, 1e6):
        with pytest.raises(ValueError, match="viewing_distance_mm: expected a distance in millimetres from 50 to 100000"):
            PressOptions(viewing_distance_mm=bad)
    with pytest.raises(ValueError, match="viewing_distance_mm: expected a finite number"):
        PressOptions(viewing_distance_mm=float("nan"))


@pytest.mark.parametrize("s", [1, 2, 3])
@pytest.mark.parametrize("height", [1, 2, 5, 13])
def test_the_anti_aliasing_down_the_columns_over_ragged_bands_is_the_whole_page_filter(s, height):
    import cv2

    from halftone.press.screening import anti_alias_kernel
    from halftone.press.viewing import _AntiAlias

    rng = np.random.default_rng(height * 10 + s)
    fine = rng.random((height * s, 9, 3)).astype(np.float32)  # already filtered along the rows
    aa = _AntiAlias(9, height, s, 1.7)
    out, done, a = np.empty((height, 9, 3), np.float32), 0, 0
    while a < height * s:
        n = int(rng.integers(1, 5))
        row, rows = aa.push(fine[a:a + n])
        a += n
        assert row == done
        out[row:row + rows.shape[0]] = rows
        done += rows.shape[0]
    assert done == height
    k = anti_alias_kernel(s).astype(np.float32)
    whole = cv2.sepFilter2D(fine, cv2.CV_32F, np.ones(1, np.float32), k, borderType=cv2.BORDER_REFLECT)
    np.testing.assert_allclose(out, np.maximum(whole[s // 2::s], 0) ** np.float32(1.7), rtol=2e-6, atol=2e-7)
