"""The banded job: files decoded band by band give the whole-page values, and a page streamed from its
file gives the same plates, separation, preview and report as the same page held whole."""

from __future__ import annotations

import json

import numpy as np
import pytest
import tifffile
from PIL import Image

from colorproc import ImageFileError, read_image, write_image
from halftone.press.pipeline import load, print_preview
from halftone.press.source import ArraySource, StreamedSource, open_source

pyvips = pytest.importorskip("pyvips", reason="pyvips (libvips) decodes the streamed sources")


def _photo(h=150, w=110, seed=0):
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    img = np.stack([x / w, y / h, 0.5 + 0.5 * np.sin(x / 7.0)], axis=-1) + 0.1 * rng.random((h, w, 3))
    return np.clip(img, 0, 1)


@pytest.mark.parametrize("name, bits, layout", [
    ("rgb8.png", 8, "rgb"), ("rgb16.png", 16, "rgb"), ("grey8.png", 8, "grey"), ("grey16.png", 16, "grey"),
    ("rgba8.png", 8, "rgba"), ("greya8.png", 8, "greya"), ("rgb8.jpg", 8, "rgb"), ("grey8.jpg", 8, "grey"),
    ("rgb8.tif", 8, "rgb"), ("rgb16.tif", 16, "rgb"), ("grey16.tif", 16, "grey"),
])
def test_streamed_bands_equal_the_whole_decode(tmp_path, name, bits, layout):
    img = _photo()
    rng = np.random.default_rng(1)
    data = {"rgb": img, "grey": img[..., 0], "rgba": np.dstack([img, rng.random(img.shape[:2])]),
            "greya": np.dstack([img[..., 0], rng.random(img.shape[:2])])}[layout]
    path = tmp_path / name
    if layout == "greya":  # grey + alpha (write_image has no LA mode)
        Image.fromarray(np.rint(data * 255).astype(np.uint8), "LA").save(path)
    else:
        write_image(path, data, bit_depth=bits, **({"quality": 95} if name.endswith(".jpg") else {}))
    src = open_source(path, load, None)
    assert isinstance(src, StreamedSource) and src.shape == (150, 110, 3)
    whole = load(path)
    for rows in (1, 7, 64, 500):
        got = np.concatenate([band for _, band in src.bands(rows)])
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, whole)
    assert [a for a, _ in src.bands(64)] == [0, 64, 128]


def test_what_libvips_cannot_give_as_read_image_does_is_decoded_whole(tmp_path):
    img = (_photo() * 255).astype(np.uint8)
    Image.fromarray(img).convert("P", palette=Image.ADAPTIVE).save(tmp_path / "palette.png")
    Image.fromarray(img[..., 0] > 128).save(tmp_path / "bilevel.png")
    exif = Image.Exif()
    exif[0x0112] = 6  # rotated: read_image turns it upright
    Image.fromarray(img).save(tmp_path / "rotated.jpg", exif=exif)
    write_image(tmp_path / "cmyk.tif", np.full((20, 30, 4), 0.25), mode="cmyk")
    tifffile.imwrite(tmp_path / "float.tif", _photo().astype(np.float32), photometric="rgb")
    for name in ("palette.png", "bilevel.png", "rotated.jpg", "cmyk.tif", "float.tif"):
        src = open_source(tmp_path / name, load, None)
        assert isinstance(src, ArraySource), name
        np.testing.assert_array_equal(src.array, load(tmp_path / name))
    assert read_image(tmp_path / "rotated.jpg").pixels.shape[:2] == (110, 150)
    # arrays are held whole too
    assert isinstance(open_source(_photo().astype(np.float32), load, None), ArraySource)


def test_the_pixel_guard_stays_the_readers(tmp_path):
    write_image(tmp_path / "big.png", _photo())
    assert StreamedSource.open(str(tmp_path / "big.png"), 100) is None  # read_image refuses it with its message
    with pytest.raises(ImageFileError, match="decompression bombs"):
        read_image(tmp_path / "big.png", max_pixels=100)


@pytest.mark.parametrize("options", [
    dict(dpi=600, lpi=100, ppi=150),
    dict(dpi=600, lpi=100, ppi=150, equalize="lab"),
    dict(dpi=300, lpi=60, ppi=100, separation="naive", plate_compression="group4"),
])
def test_a_page_streamed_from_its_file_equals_the_page_held_whole(tmp_path, options):
    img = (_photo(203, 157) * 255).astype(np.uint8)  # 203 rows: bands of 64 and a short last one
    write_image(tmp_path / "page.png", img)
    streamed = print_preview(str(tmp_path / "page.png"), tmp_path / "a", **options)
    held = print_preview(load(tmp_path / "page.png"), tmp_path / "b", **options)
    for name in ("plate-C.tif", "plate-M.tif", "plate-Y.tif", "plate-K.tif", "separation.tif"):
        np.testing.assert_array_equal(read_image(tmp_path / "a" / name).pixels, read_image(tmp_path / "b" / name).pixels)
    for name in ("preview.png", "loupe.png"):
        np.testing.assert_array_equal(read_image(tmp_path / "a" / name).pixels,
                                      read_image(tmp_path / "b" / name).pixels)
    for key in ("color_error", "color_error_per_pixel", "color_error_contone"):
        for stat in ("mean", "p95", "max"):
            assert streamed[key][stat] == held[key][stat]
    def steady(rep):  # what does not depend on timing or on the lookup table's cache
        return {k: v for k, v in rep.items() if not k.endswith("_s") and k != "lut_source"}

    assert steady(streamed["separation"]) == steady(held["separation"])
    assert streamed["ink"]["area_touched"] == held["ink"]["area_touched"]
    np.testing.assert_allclose(list(streamed["ink"]["mean_ink"].values()), list(held["ink"]["mean_ink"].values()),
                               rtol=1e-12)
    assert json.loads((tmp_path / "a" / "report.json").read_text())["sizes"] == streamed["sizes"]


def test_a_truncated_or_damaged_file_is_refused_as_read_image_refuses_it(tmp_path):
    write_image(tmp_path / "whole.png", _photo(300, 200))
    data = (tmp_path / "whole.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[:len(data) // 2])
    write_image(tmp_path / "whole.jpg", _photo(300, 200))
    jpeg = (tmp_path / "whole.jpg").read_bytes()
    (tmp_path / "cut.jpg").write_bytes(jpeg[:len(jpeg) // 2])
    for name in ("cut.png", "cut.jpg"):
        with pytest.raises(ImageFileError):
            load(tmp_path / name)
        with pytest.raises(ImageFileError, match=name):
            print_preview(str(tmp_path / name), tmp_path / "out")
        assert not (tmp_path / "out").exists()


def test_a_grey_png_with_a_transparent_colour_reads_one_way(tmp_path):
    # libvips adds an alpha band for a tRNS colour that read_image's 16-bit reader ignores: such a
    # file is decoded whole, so that every screening sees the same pixels
    img = np.zeros((20, 30), np.uint16)
    img[:, 15:] = 40000
    Image.fromarray(img).save(tmp_path / "g16.png", transparency=0)
    assert isinstance(open_source(tmp_path / "g16.png", load, None), ArraySource)


def test_a_wider_page_is_read_in_fewer_rows_a_band():
    from halftone.press.source import BAND_PIXELS, BAND_ROWS, MIN_BAND_ROWS, band_rows

    assert band_rows(2480) == BAND_ROWS == 64  # A4 at 300 ppi
    assert band_rows(500) == BAND_ROWS
    assert band_rows(4961) == 31 and band_rows(9933) == 15  # A2, A0
    assert band_rows(10 ** 6) == MIN_BAND_ROWS
    for w in (2481, 4961, 9933, 14043):
        assert band_rows(w) * w <= BAND_PIXELS
