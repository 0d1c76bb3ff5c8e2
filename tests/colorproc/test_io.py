"""Tests of colorproc.io: round trips, metadata, independent readers, RAW, errors, atomic writes.

Every fixture is generated in ``tmp_path``; nothing binary is committed. Tolerances are stated where
the format is lossy: JPEG at quality 95 with 4:4:4 chroma, on a smooth image, within 6/255 of the
original at every pixel (mean error within 1/255).
"""

from __future__ import annotations

import os
import struct
import time
import warnings
import zlib

import cv2
import numpy as np
import pytest
import tifffile
from PIL import Image, ImageCms, ImageOps

import colorproc.io as colorproc_io
from colorproc.errors import ImageFileError, ImageTypeError, ImageValueError
from colorproc.io import (
    DEFAULT_MAX_PIXELS,
    DEMOSAIC_METHODS,
    ClippingWarning,
    ImageData,
    RawMosaic,
    detect_format,
    read_image,
    read_raw_mosaic,
    write_image,
)

RNG_SEED = 20240611


@pytest.fixture
def rng():
    return np.random.default_rng(RNG_SEED)


@pytest.fixture(scope="module")
def srgb_icc():
    return ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()


def _random(rng, bits, channels, shape=(24, 33)):
    dtype = np.uint8 if bits == 8 else np.uint16
    full = shape if channels == 1 else (*shape, channels)
    return rng.integers(0, 2**bits, full, dtype=dtype)


def _levels(pixels, bits):
    return np.rint(pixels.astype(np.float64) * (2**bits - 1)).astype(np.int64)


def _smooth_rgb(h=48, w=64):
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x / (w - 1), y / (h - 1), 0.5 + 0.4 * np.sin(x / 9.0) * np.cos(y / 7.0)], axis=-1)


# ------------------------------------------------------------------------------------------------
# Hand-made PNG files: an independent writer, no library involved


def _chunk(ctype: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + ctype + data + struct.pack(">I", zlib.crc32(ctype + data))


def _png_bytes(arr: np.ndarray, color_type: int, bit_depth: int = 16, extra: bytes = b"") -> bytes:
    """A PNG from raw samples, filter type 0 on every row."""
    h, w = arr.shape[:2]
    dt = ">u2" if bit_depth == 16 else "u1"
    rows = b"".join(b"\x00" + np.ascontiguousarray(arr[y]).astype(dt).tobytes() for y in range(h))
    ihdr = struct.pack(">IIBBBBB", w, h, bit_depth, color_type, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", ihdr)
        + extra
        + _chunk(b"IDAT", zlib.compress(rows))
        + _chunk(b"IEND", b"")
    )


# ------------------------------------------------------------------------------------------------
# Round trips


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("ext", ["png", "tif"])
def test_lossless_round_trip_exact(tmp_path, rng, ext, bits, channels):
    a = _random(rng, bits, channels)
    path = tmp_path / f"img.{ext}"
    write_image(path, a)
    img = read_image(path, alpha="keep")
    assert isinstance(img, ImageData)
    assert img.pixels.dtype == np.float32
    assert img.bit_depth == bits
    assert img.layout == {1: "grey", 3: "rgb", 4: "rgba"}[channels]
    assert img.encoding == "srgb" and not img.is_raw
    assert img.format == {"png": "PNG", "tif": "TIFF"}[ext]
    assert img.had_alpha == (channels == 4)
    np.testing.assert_array_equal(_levels(img.pixels, bits), a)


@pytest.mark.parametrize("bits", [8, 16])
def test_float_input_round_trip_is_exact_at_the_written_depth(tmp_path, rng, bits):
    levels = _random(rng, bits, 3)
    f = levels / (2**bits - 1)  # float64 input
    write_image(tmp_path / "f.png", f, bit_depth=bits)
    back = read_image(tmp_path / "f.png").pixels
    np.testing.assert_array_equal(_levels(back, bits), levels)
    # writing what was read gives the same file content again
    write_image(tmp_path / "g.png", back, bit_depth=bits)
    np.testing.assert_array_equal(read_image(tmp_path / "g.png").pixels, back)


def test_sixteen_bit_keeps_levels_that_eight_bit_cannot(tmp_path):
    f = np.full((4, 5, 3), 1000 / 65535)
    write_image(tmp_path / "a.png", f, bit_depth=16)
    write_image(tmp_path / "a.tif", f, bit_depth=16)
    for name in ("a.png", "a.tif"):
        assert np.all(_levels(read_image(tmp_path / name).pixels, 16) == 1000)


def test_float32_tiff_is_stored_unclipped(tmp_path, rng):
    f = rng.random((10, 12, 3)).astype(np.float32)
    f[0, 0] = (-0.25, 1.5, 0.5)  # out of range passes through float output without a warning
    write_image(tmp_path / "f.tif", f, bit_depth=32)
    img = read_image(tmp_path / "f.tif")
    assert img.bit_depth == 32 and img.pixels.dtype == np.float32
    np.testing.assert_array_equal(img.pixels, f)


@pytest.mark.parametrize("channels", [1, 3])
def test_bmp_round_trip_exact(tmp_path, rng, channels):
    a = _random(rng, 8, channels)
    write_image(tmp_path / "a.bmp", a)
    img = read_image(tmp_path / "a.bmp")
    assert img.format == "BMP"
    np.testing.assert_array_equal(_levels(img.pixels, 8), a)


@pytest.mark.parametrize("channels", [3, 4])
def test_webp_lossless_round_trip_exact(tmp_path, rng, channels):
    a = _random(rng, 8, channels)
    if channels == 4:
        a[:3, :3, 3] = 0  # colour under fully transparent pixels is kept too (exact mode)
    write_image(tmp_path / "a.webp", a)
    img = read_image(tmp_path / "a.webp", alpha="keep")
    assert img.format == "WEBP"
    np.testing.assert_array_equal(_levels(img.pixels, 8), a)


def test_webp_grey_is_stored_as_rgb(tmp_path, rng):
    a = _random(rng, 8, 1)
    write_image(tmp_path / "g.webp", a)
    px = read_image(tmp_path / "g.webp").pixels
    assert px.shape == (*a.shape, 3)
    for c in range(3):
        np.testing.assert_array_equal(_levels(px[..., c], 8), a)


def test_webp_lossy_is_close(tmp_path):
    f = _smooth_rgb()
    write_image(tmp_path / "l.webp", f, lossless=False, quality=90)
    err = np.abs(read_image(tmp_path / "l.webp").pixels - f)
    assert err.max() < 24 / 255 and err.mean() < 2 / 255  # lossy WebP is 4:2:0 chroma


@pytest.mark.parametrize("grey", [False, True])
def test_jpeg_round_trip_within_tolerance(tmp_path, grey):
    f = _smooth_rgb()
    if grey:
        f = f[..., 1]
    write_image(tmp_path / "a.jpg", f, quality=95)
    img = read_image(tmp_path / "a.jpg")
    assert img.format == "JPEG" and img.bit_depth == 8 and img.pixels.shape == f.shape
    err = np.abs(img.pixels - f)
    assert err.max() <= 6 / 255
    assert err.mean() <= 1 / 255


def test_one_bit_png_and_bmp_round_trip(tmp_path, rng):
    b = rng.random((37, 45)) < 0.5
    for name in ("b.png", "b.bmp"):
        write_image(tmp_path / name, b)
        img = read_image(tmp_path / name)
        assert img.bit_depth == 1 and img.layout == "grey"
        np.testing.assert_array_equal(img.pixels, b.astype(np.float32))


def test_uint16_input_defaults_to_sixteen_bits_and_uint8_is_written_as_is(tmp_path, rng):
    a16 = _random(rng, 16, 3)
    write_image(tmp_path / "a.png", a16)
    assert read_image(tmp_path / "a.png").bit_depth == 16
    a8 = _random(rng, 8, 3)
    write_image(tmp_path / "b.png", a8, bit_depth=16)  # scaled exactly by 257
    back = _levels(read_image(tmp_path / "b.png").pixels, 16)
    np.testing.assert_array_equal(back, a8.astype(np.int64) * 257)


# ------------------------------------------------------------------------------------------------
# Metadata


def test_png_dpi_that_is_not_whole_is_kept(tmp_path):
    write_image(tmp_path / "t.png", np.zeros((2, 2)), dpi=72.27)  # 2845 pixels per metre
    assert read_image(tmp_path / "t.png").dpi == pytest.approx((72.2630, 72.2630), abs=1e-4)


@pytest.mark.parametrize(
    "name,bits", [("m.png", 8), ("m.png", 16), ("m.tif", 8), ("m.tif", 16), ("m.jpg", 8)]
)
def test_dpi_and_icc_preserved(tmp_path, rng, srgb_icc, name, bits):
    a = _random(rng, bits, 3)
    write_image(tmp_path / name, a, dpi=(300, 600), icc_profile=srgb_icc)
    img = read_image(tmp_path / name)
    assert img.icc_profile == srgb_icc
    assert img.dpi == (300.0, 600.0)  # PNG's whole pixels per metre (11811 /m) read as the whole dpi
    # an independent reader sees the same metadata
    with Image.open(tmp_path / name) as im:
        assert im.info["icc_profile"] == srgb_icc
        assert im.info["dpi"] == pytest.approx((300, 600), abs=0.01)
        if name.endswith(".png"):
            im.verify()  # chunk order and CRCs are valid


@pytest.mark.parametrize("name,channels", [("z.png", 1), ("z.png", 3), ("z.png", 4), ("z.tif", 1), ("z.tif", 3)])
def test_compress_level_is_lossless(tmp_path, rng, name, channels):
    # every zlib level writes the same pixels and resolution (Pillow reads them back)
    y, x = np.mgrid[0:64, 0:96]
    smooth = ((x + y) % 256).astype(np.uint8)
    a = np.repeat(smooth[..., None], channels, axis=2) if channels > 1 else smooth
    a = a.copy()
    a[::7, ::5] = rng.integers(0, 256, a[::7, ::5].shape, dtype=np.uint8)
    for level in (1, 6, 9):
        path = tmp_path / f"{level}-{name}"
        write_image(path, a, compress_level=level, dpi=150)
        with Image.open(path) as im:
            np.testing.assert_array_equal(np.asarray(im), a)
            assert im.info["dpi"] == pytest.approx((150, 150), abs=0.05)  # PNG: pixels per metre
    for bad in (0, 10, 2.5, True):
        with pytest.raises(ImageValueError, match="compress_level"):
            write_image(tmp_path / name, a, compress_level=bad)


def test_tiff_metadata_tags_written(tmp_path, rng, srgb_icc):
    write_image(tmp_path / "t.tif", _random(rng, 16, 3), dpi=300, icc_profile=srgb_icc)
    with tifffile.TiffFile(tmp_path / "t.tif") as tf:
        page = tf.pages[0]
        assert page.tags["XResolution"].value == (300, 1)
        assert page.tags["YResolution"].value == (300, 1)
        assert int(page.tags["ResolutionUnit"].value) == 2  # inch
        assert page.tags["InterColorProfile"].value == srgb_icc
        assert page.bitspersample == 16 and int(page.photometric) == 2


def test_webp_icc_and_bmp_dpi(tmp_path, rng, srgb_icc):
    write_image(tmp_path / "a.webp", _random(rng, 8, 3), icc_profile=srgb_icc)
    assert read_image(tmp_path / "a.webp").icc_profile == srgb_icc
    write_image(tmp_path / "a.bmp", _random(rng, 8, 3), dpi=150)
    # BMP stores whole pixels per metre: 150 dpi is 5905.5 /m, stored as 5906 (150.012 dpi)
    assert read_image(tmp_path / "a.bmp").dpi == pytest.approx((150, 150), rel=1e-4)


def test_tiff_dpi_in_centimetres_is_converted(tmp_path, rng):
    tifffile.imwrite(
        tmp_path / "cm.tif", _random(rng, 8, 1), photometric="minisblack", resolution=(100, 100),
        resolutionunit="CENTIMETER",
    )
    assert read_image(tmp_path / "cm.tif").dpi == pytest.approx((254, 254))


# ------------------------------------------------------------------------------------------------
# CMYK and 1-bit TIFF


@pytest.mark.parametrize("bits", [8, 16])
def test_cmyk_tiff_round_trip(tmp_path, rng, bits):
    levels = _random(rng, bits, 4)
    coverage = levels / (2**bits - 1)
    write_image(tmp_path / "c.tif", coverage, mode="cmyk", bit_depth=bits)
    with tifffile.TiffFile(tmp_path / "c.tif") as tf:
        page = tf.pages[0]
        assert int(page.photometric) == 5  # separated
        assert int(page.tags["InkSet"].value) == 1  # CMYK
        assert page.samplesperpixel == 4 and page.bitspersample == bits
        np.testing.assert_array_equal(page.asarray(), levels)
    img = read_image(tmp_path / "c.tif")
    assert img.layout == "cmyk" and img.encoding == "coverage"
    assert img.pixels.shape == coverage.shape
    np.testing.assert_array_equal(_levels(img.pixels, bits), levels)


def test_cmyk_jpeg_round_trip(tmp_path):
    coverage = np.concatenate([_smooth_rgb(), _smooth_rgb()[..., :1] * 0.5], axis=-1)
    write_image(tmp_path / "c.jpg", coverage, mode="cmyk")
    with Image.open(tmp_path / "c.jpg") as im:
        assert im.mode == "CMYK"
    img = read_image(tmp_path / "c.jpg")
    assert img.layout == "cmyk" and img.encoding == "coverage"
    assert np.abs(img.pixels - coverage).max() <= 4 / 255


def test_cmyk_jpeg_keeps_its_dpi_without_a_jfif_marker(tmp_path):
    # JFIF allows 1 or 3 components: a CMYK JPEG carries Adobe's APP14, and its resolution in EXIF
    coverage = np.full((8, 8, 4), 0.25)
    write_image(tmp_path / "c.jpg", coverage, mode="cmyk", dpi=300)
    data = (tmp_path / "c.jpg").read_bytes()
    assert b"JFIF\x00" not in data[:64] and b"Adobe" in data
    assert read_image(tmp_path / "c.jpg").dpi == (300.0, 300.0)
    with Image.open(tmp_path / "c.jpg") as im:
        assert im.info["dpi"] == (300.0, 300.0) and im.mode == "CMYK"


@pytest.mark.parametrize("compression,tag", [(None, 4), ("deflate", 8)])
def test_one_bit_tiff_bit_exact_with_dpi(tmp_path, rng, compression, tag):
    white = rng.random((61, 83)) < 0.3  # True = white paper, False = black (ink)
    path = tmp_path / "plate.tif"
    write_image(path, white, dpi=1200, compression=compression)
    assert path.stat().st_size < 4096
    with tifffile.TiffFile(path) as tf:
        page = tf.pages[0]
        assert page.bitspersample == 1 and page.samplesperpixel == 1
        assert int(page.compression) == tag  # 4: CCITT Group 4, 8: Adobe deflate
        assert int(page.photometric) == 0  # MinIsWhite: a set bit is black
        assert page.tags["XResolution"].value == (1200, 1)
        assert page.tags["YResolution"].value == (1200, 1)
        assert int(page.tags["ResolutionUnit"].value) == 2
        if compression == "deflate":  # tifffile can decode this one: check the stored bits
            np.testing.assert_array_equal(page.asarray(), ~white)
    img = read_image(path)
    assert img.bit_depth == 1 and img.dpi == (1200.0, 1200.0)
    np.testing.assert_array_equal(img.pixels, white.astype(np.float32))
    # independent decoder: OpenCV's libtiff
    decoded = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(decoded > 127, white)


def test_one_bit_rejects_grey_values(tmp_path):
    with pytest.raises(ImageValueError, match="exactly 0 or 1"):
        write_image(tmp_path / "x.tif", np.full((4, 4), 0.5), mode="1bit")
    assert not (tmp_path / "x.tif").exists()
    write_image(tmp_path / "y.tif", np.eye(4), mode="1bit")  # exact 0/1 floats are fine
    np.testing.assert_array_equal(read_image(tmp_path / "y.tif").pixels, np.eye(4))


# ------------------------------------------------------------------------------------------------
# Independent readers and writers


@pytest.mark.parametrize("color_type,channels", [(0, 1), (2, 3), (4, 2), (6, 4)])
def test_sixteen_bit_png_matches_hand_made_file(tmp_path, rng, color_type, channels):
    a = _random(rng, 16, channels) if channels > 1 else _random(rng, 16, 1)
    path = tmp_path / "hand.png"
    path.write_bytes(_png_bytes(a, color_type))
    img = read_image(path, alpha="keep")
    assert img.bit_depth == 16
    got = _levels(img.pixels, 16)
    if color_type == 4:  # grey + alpha comes back as RGBA
        expected = np.stack([a[..., 0]] * 3 + [a[..., 1]], axis=-1)
    else:
        expected = a
    np.testing.assert_array_equal(got, expected)


def test_png_tRNS_colour_key_becomes_alpha(tmp_path, rng):
    a = _random(rng, 16, 3)
    a[0, 0] = (1, 2, 3)
    a[a[..., 0] == 1] += 7  # only pixel (0, 0) has the key
    a[0, 0] = (1, 2, 3)
    path = tmp_path / "key.png"
    path.write_bytes(_png_bytes(a, 2, extra=_chunk(b"tRNS", struct.pack(">HHH", 1, 2, 3))))
    img = read_image(path, alpha="keep")
    assert img.had_alpha and img.pixels[0, 0, 3] == 0 and np.all(img.pixels[1:, :, 3] == 1)


def test_eight_bit_reads_match_pillow_and_opencv(tmp_path, rng):
    a = _random(rng, 8, 3)
    Image.fromarray(a).save(tmp_path / "p.png")
    cv2.imwrite(str(tmp_path / "c.png"), a[..., ::-1])
    for name in ("p.png", "c.png"):
        np.testing.assert_array_equal(_levels(read_image(tmp_path / name).pixels, 8), a)


def test_sixteen_bit_writes_match_independent_readers(tmp_path, rng):
    rgb = _random(rng, 16, 3)
    grey = _random(rng, 16, 1)
    write_image(tmp_path / "rgb.png", rgb)
    write_image(tmp_path / "rgb.tif", rgb)
    write_image(tmp_path / "grey.png", grey)
    for name in ("rgb.png", "rgb.tif"):  # OpenCV (libpng, libtiff) returns BGR
        np.testing.assert_array_equal(cv2.imread(str(tmp_path / name), cv2.IMREAD_UNCHANGED)[..., ::-1], rgb)
    with Image.open(tmp_path / "grey.png") as im:
        assert im.mode.startswith("I;16")
        np.testing.assert_array_equal(np.asarray(im).astype(np.uint16), grey)


def test_palette_png_with_transparency(tmp_path):
    px = np.zeros((4, 6), np.uint8)
    px[:, 3:] = 1
    im = Image.frombytes("P", (6, 4), px.tobytes())
    im.putpalette([255, 0, 0, 0, 0, 255] + [0] * (256 * 3 - 6))
    im.save(tmp_path / "p.png", transparency=1)  # index 1 (blue) is transparent
    kept = read_image(tmp_path / "p.png", alpha="keep")
    assert kept.layout == "rgba" and kept.bit_depth == 8
    np.testing.assert_array_equal(kept.pixels[0, 0], [1, 0, 0, 1])
    np.testing.assert_array_equal(kept.pixels[0, 5], [0, 0, 1, 0])
    comp = read_image(tmp_path / "p.png")
    np.testing.assert_array_equal(comp.pixels[0, 5], [1, 1, 1])  # white paper shows through


# ------------------------------------------------------------------------------------------------
# Alpha and orientation


def test_alpha_policies(tmp_path):
    rgba = np.zeros((2, 2, 4))
    rgba[..., 0] = 0.6
    rgba[..., 3] = [[0, 0.2], [0.6, 1]]
    q = np.rint(rgba * 255) / 255
    write_image(tmp_path / "a.png", rgba)
    kept = read_image(tmp_path / "a.png", alpha="keep").pixels
    np.testing.assert_allclose(kept, q, atol=1e-6)
    dropped = read_image(tmp_path / "a.png", alpha="drop")
    assert dropped.had_alpha and dropped.layout == "rgb"
    np.testing.assert_allclose(dropped.pixels, q[..., :3], atol=1e-6)
    comp = read_image(tmp_path / "a.png").pixels  # default: over white
    a = q[..., 3:]
    np.testing.assert_allclose(comp, q[..., :3] * a + (1 - a), atol=1e-6)
    black = read_image(tmp_path / "a.png", background=0.0).pixels
    np.testing.assert_allclose(black, q[..., :3] * a, atol=1e-6)
    coloured = read_image(tmp_path / "a.png", background=(0.0, 0.5, 1.0)).pixels
    np.testing.assert_allclose(coloured, q[..., :3] * a + np.array([0, 0.5, 1]) * (1 - a), atol=1e-6)


def test_grey_alpha_and_associated_alpha(tmp_path):
    la = np.array([[[100, 0], [100, 255]], [[200, 51], [0, 128]]], np.uint8)
    Image.frombytes("LA", (2, 2), la.tobytes()).save(tmp_path / "la.png")
    kept = read_image(tmp_path / "la.png", alpha="keep")
    assert kept.layout == "rgba" and kept.pixels.shape == (2, 2, 4)
    np.testing.assert_array_equal(_levels(kept.pixels[..., 1], 8), la[..., 0])
    comp = read_image(tmp_path / "la.png")
    assert comp.layout == "grey"
    g, a = la[..., 0] / 255, la[..., 1] / 255
    np.testing.assert_allclose(comp.pixels, g * a + 1 - a, atol=1e-6)
    # associated (premultiplied) alpha in TIFF: composite is c + (1 - a), keep divides it out
    rgb = np.full((2, 2, 3), 0.8)
    alpha = np.array([[1.0, 0.5], [0.25, 0.0]])
    stored = np.concatenate([rgb * alpha[..., None], alpha[..., None]], axis=-1).astype(np.float32)
    tifffile.imwrite(tmp_path / "assoc.tif", stored, photometric="rgb", extrasamples=["assocalpha"])
    comp = read_image(tmp_path / "assoc.tif").pixels
    np.testing.assert_allclose(comp, stored[..., :3] + (1 - alpha[..., None]), atol=1e-6)
    kept = read_image(tmp_path / "assoc.tif", alpha="keep").pixels
    np.testing.assert_allclose(kept[:, :, :3][alpha > 0], 0.8, atol=1e-6)
    np.testing.assert_allclose(kept[..., 3], alpha, atol=1e-7)


@pytest.mark.parametrize("code", range(1, 9))
def test_orientation_matches_pillow_exif_transpose(tmp_path, rng, code):
    a = _random(rng, 8, 3, shape=(4, 7))
    im = Image.fromarray(a)
    exif = im.getexif()
    exif[274] = code
    im.save(tmp_path / "o.png", exif=exif)
    with Image.open(tmp_path / "o.png") as ref:
        expected = np.asarray(ImageOps.exif_transpose(ref))
    np.testing.assert_array_equal(_levels(read_image(tmp_path / "o.png").pixels, 8), expected)
    np.testing.assert_array_equal(_levels(read_image(tmp_path / "o.png", orient=False).pixels, 8), a)
    tifffile.imwrite(tmp_path / "o.tif", a, photometric="rgb", extratags=[(274, "H", 1, code, True)])
    np.testing.assert_array_equal(_levels(read_image(tmp_path / "o.tif").pixels, 8), expected)


# ------------------------------------------------------------------------------------------------
# Camera RAW: a DNG written with tifffile

BLACK, WHITE = 256, 16383


def _rational(values, denominator=10000):
    out = []
    for v in values:
        out += [int(round(v * denominator)), denominator]
    return tuple(out)


def _write_dng(path, mosaic, *, cfa=(0, 1, 1, 2), neutral=(1.0, 1.0, 1.0), black=BLACK, white=WHITE):
    """A minimal Bayer DNG: identity ColorMatrix1 (camera = XYZ), D65 calibration."""
    tags = [
        (50706, "B", 4, (1, 4, 0, 0), True),  # DNGVersion
        (50707, "B", 4, (1, 1, 0, 0), True),  # DNGBackwardVersion
        (50708, "s", 0, "colorproc test camera", True),  # UniqueCameraModel
        (33421, "H", 2, (2, 2), True),  # CFARepeatPatternDim
        (33422, "B", 4, tuple(cfa), True),  # CFAPattern: 0 R, 1 G, 2 B
        (50714, "H", 1, (black,), True),  # BlackLevel
        (50717, "H", 1, (white,), True),  # WhiteLevel
        (50721, "2i", 9, _rational(np.eye(3).ravel()), True),  # ColorMatrix1
        (50778, "H", 1, (21,), True),  # CalibrationIlluminant1: D65
        (50728, "2I", 3, _rational(neutral), True),  # AsShotNeutral
    ]
    tifffile.imwrite(path, np.asarray(mosaic, np.uint16), photometric=32803, extratags=tags, metadata=None)


def _bayer_flat(levels_rgb, shape=(48, 64)):
    """A flat RGGB mosaic with the given raw values for R, G and B sites."""
    m = np.empty(shape, np.uint16)
    r, g, b = levels_rgb
    m[0::2, 0::2] = r
    m[0::2, 1::2] = g
    m[1::2, 0::2] = g
    m[1::2, 1::2] = b
    return m


def test_raw_mosaic_bit_for_bit(tmp_path, rng):
    mosaic = rng.integers(BLACK, WHITE + 1, (48, 64), dtype=np.uint16)
    _write_dng(tmp_path / "r.dng", mosaic)
    raw = read_raw_mosaic(tmp_path / "r.dng")
    assert isinstance(raw, RawMosaic)
    assert raw.mosaic.dtype == np.uint16
    np.testing.assert_array_equal(raw.mosaic, mosaic)
    assert raw.cfa_pattern == "RGGB"
    assert raw.black_level == (BLACK,) * 4 and raw.white_level == WHITE
    _write_dng(tmp_path / "b.dng", mosaic, cfa=(2, 1, 1, 0))
    assert read_raw_mosaic(tmp_path / "b.dng").cfa_pattern == "BGGR"


def test_raw_is_linear_without_auto_brightening(tmp_path):
    """Flat halves at black + s and black + 2s: output doubles, at the level (v - black)/(white - black)."""
    s = 1500
    m = _bayer_flat((BLACK + s,) * 3)
    m[:, 32:] = BLACK + 2 * s
    _write_dng(tmp_path / "lin.dng", m)
    img = read_image(tmp_path / "lin.dng")
    assert img.is_raw and img.encoding == "linear" and img.format == "DNG"
    assert img.pixels.dtype == np.float32 and img.pixels.shape == (48, 64, 3) and img.bit_depth == 16
    left = img.pixels[8:-8, 6:26].mean(axis=(0, 1))
    right = img.pixels[8:-8, 38:58].mean(axis=(0, 1))
    expected = s / (WHITE - BLACK)
    np.testing.assert_allclose(left, expected, rtol=0.005)  # no auto-bright, no maximum rescaling
    np.testing.assert_allclose(right / left, 2.0, rtol=0.005)  # linear: no gamma


def test_raw_applies_camera_white_balance(tmp_path):
    """A grey seen through AsShotNeutral (0.5, 1, 0.8) comes out neutral at the green level."""
    s = 3000
    neutral = (0.5, 1.0, 0.8)
    m = _bayer_flat(tuple(BLACK + round(n * s) for n in neutral))
    _write_dng(tmp_path / "wb.dng", m, neutral=neutral)
    raw = read_raw_mosaic(tmp_path / "wb.dng")
    np.testing.assert_allclose(raw.camera_whitebalance[:3], (2.0, 1.0, 1.25), rtol=1e-3)
    px = read_image(tmp_path / "wb.dng").pixels[8:-8, 8:-8].mean(axis=(0, 1))
    np.testing.assert_allclose(px, s / (WHITE - BLACK), rtol=0.005)


@pytest.mark.parametrize("method", DEMOSAIC_METHODS)
def test_raw_demosaic_selection(tmp_path, rng, method):
    s = 2000
    _write_dng(tmp_path / "flat.dng", _bayer_flat((BLACK + s,) * 3))
    flat = read_image(tmp_path / "flat.dng", raw_demosaic=method.lower()).pixels[8:-8, 8:-8]
    tol = 0.02 if method in ("DHT", "AAHD") else 0.005  # FACTS: DHT and AAHD bias flat patches
    assert np.abs(flat - s / (WHITE - BLACK)).max() < tol


def test_raw_demosaic_methods_differ_on_detail(tmp_path, rng):
    _write_dng(tmp_path / "n.dng", rng.integers(BLACK, 8000, (48, 64), dtype=np.uint16))
    lin = read_image(tmp_path / "n.dng", raw_demosaic="LINEAR").pixels
    ahd = read_image(tmp_path / "n.dng", raw_demosaic="AHD").pixels
    also_lin = read_image(tmp_path / "n.dng", raw_demosaic="bilinear").pixels
    assert np.abs(lin - ahd).max() > 0.01
    np.testing.assert_array_equal(lin, also_lin)


def test_raw_demosaic_unknown_name(tmp_path):
    _write_dng(tmp_path / "r.dng", _bayer_flat((2000,) * 3))
    with pytest.raises(ValueError, match="expected one of LINEAR, VNG, PPG, AHD, DCB, DHT, AAHD"):
        read_image(tmp_path / "r.dng", raw_demosaic="AMAZE")
    with pytest.raises(ImageValueError, match="raw_demosaic"):
        read_image(tmp_path / "r.dng", raw_demosaic=3)


def test_dng_named_tif_is_read_as_raw_and_raw_errors(tmp_path):
    m = _bayer_flat((BLACK + 1000,) * 3)
    _write_dng(tmp_path / "camera.tif", m)
    assert read_image(tmp_path / "camera.tif").is_raw
    with pytest.raises(ImageFileError, match="max_pixels"):
        read_raw_mosaic(tmp_path / "camera.tif", max_pixels=100)
    (tmp_path / "junk.nef").write_bytes(b"\x00garbage" * 100)
    with pytest.raises(ImageFileError, match="junk.nef"):
        read_image(tmp_path / "junk.nef")
    write_image(tmp_path / "p.png", np.zeros((4, 4)))
    with pytest.raises(ImageFileError, match="p.png"):
        read_raw_mosaic(tmp_path / "p.png")
    _write_dng(tmp_path / "cut.dng", m)
    data = (tmp_path / "cut.dng").read_bytes()
    (tmp_path / "cut.dng").write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageFileError, match="cut.dng.*truncated"):
        read_image(tmp_path / "cut.dng")


# ------------------------------------------------------------------------------------------------
# Errors on reading


def _good_png(tmp_path, rng, name="good.png", bits=8):
    path = tmp_path / name
    write_image(path, _random(rng, bits, 3, shape=(64, 80)))
    return path


def test_missing_directory_empty(tmp_path):
    with pytest.raises(ImageFileError, match="nothere.png.*no such file"):
        read_image(tmp_path / "nothere.png")
    (tmp_path / "adir.png").mkdir()
    with pytest.raises(ImageFileError, match="adir.png.*directory"):
        read_image(tmp_path / "adir.png")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(ImageFileError, match="empty.png.*empty"):
        read_image(tmp_path / "empty.png")
    err = pytest.raises(ImageFileError, read_image, tmp_path / "nothere.png").value
    assert isinstance(err, OSError) and err.path.endswith("nothere.png")


def test_permission_denied(tmp_path, rng, monkeypatch):
    path = _good_png(tmp_path, rng, "locked.png")
    if hasattr(os, "geteuid") and os.geteuid() != 0:  # root reads any file: simulate it below
        path.chmod(0)
        try:
            with pytest.raises(ImageFileError, match="locked.png.*permission"):
                read_image(path)
        finally:
            path.chmod(0o644)

    real_open = os.open

    def denied(name, *args, **kwargs):
        if os.fspath(name) == str(path):
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(name, *args, **kwargs)

    monkeypatch.setattr(os, "open", denied)
    with pytest.raises(ImageFileError, match="locked.png.*permission denied"):
        read_image(path)


@pytest.mark.parametrize(
    "name,bits", [("t.png", 8), ("t16.png", 16), ("t.jpg", 8), ("t.tif", 16), ("t.webp", 8)]
)
def test_truncated_files_raise(tmp_path, rng, name, bits):
    path = tmp_path / name
    write_image(path, _random(rng, bits, 3, shape=(64, 80)))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageFileError, match=name.replace(".", r"\.")):
        read_image(path)


def test_random_bytes_and_misnamed_files(tmp_path, rng):
    (tmp_path / "noise.png").write_bytes(rng.integers(0, 256, 500, dtype=np.uint8).tobytes())
    with pytest.raises(ImageFileError, match="noise.png.*not a supported image format"):
        read_image(tmp_path / "noise.png")
    # documented: content decides, the extension does not
    a = _random(rng, 8, 3)
    write_image(tmp_path / "real.png", a)
    os.replace(tmp_path / "real.png", tmp_path / "fake.jpg")
    img = read_image(tmp_path / "fake.jpg")
    assert img.format == "PNG"
    np.testing.assert_array_equal(_levels(img.pixels, 8), a)
    assert detect_format(tmp_path / "fake.jpg") == "PNG"
    (tmp_path / "x.gif").write_bytes(b"GIF89a" + bytes(40))
    with pytest.raises(ImageFileError, match="x.gif.*not a supported image format"):
        read_image(tmp_path / "x.gif")


def test_absurd_dimensions_refused_before_decoding(tmp_path):
    ihdr = struct.pack(">IIBBBBB", 100000, 100000, 8, 2, 0, 0, 0)
    idat = _chunk(b"IDAT", zlib.compress(b"\x00" * 16))  # far too little data: never decoded
    data = b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + idat + _chunk(b"IEND", b"")
    path = tmp_path / "bomb.png"
    path.write_bytes(data)
    t0 = time.perf_counter()
    with pytest.raises(ImageFileError, match=r"bomb.png.*100000 x 100000.*max_pixels=None") as info:
        read_image(path)
    assert time.perf_counter() - t0 < 1.0
    assert f"{DEFAULT_MAX_PIXELS:,}" in str(info.value)
    ihdr16 = struct.pack(">IIBBBBB", 100000, 100000, 16, 2, 0, 0, 0)
    path.write_bytes(data.replace(_chunk(b"IHDR", ihdr), _chunk(b"IHDR", ihdr16)))
    with pytest.raises(ImageFileError, match="100000 x 100000"):
        read_image(path)


@pytest.mark.parametrize("name", ["m.png", "m16.png", "m.jpg", "m.tif", "m.bmp", "m.webp"])
def test_max_pixels_checked_for_every_format(tmp_path, rng, name):
    bits = 16 if "16" in name else 8
    write_image(tmp_path / name, _random(rng, bits, 3, shape=(20, 30)))
    with pytest.raises(ImageFileError, match=r"30 x 20 = 600 pixels.*max_pixels=599"):
        read_image(tmp_path / name, max_pixels=599)
    assert read_image(tmp_path / name, max_pixels=600).pixels.shape == (20, 30, 3)
    assert read_image(tmp_path / name, max_pixels=None).pixels.shape == (20, 30, 3)
    with pytest.raises(ImageValueError, match="max_pixels"):
        read_image(tmp_path / name, max_pixels=0)


def test_unsupported_tiff_modes(tmp_path, rng):
    signed = rng.integers(-5, 5, (4, 4), dtype=np.int16)
    tifffile.imwrite(tmp_path / "signed.tif", signed, photometric="minisblack")
    with pytest.raises(ImageFileError, match="signed.tif.*signed integer"):
        read_image(tmp_path / "signed.tif")
    tifffile.imwrite(tmp_path / "lab.tif", _random(rng, 8, 3), photometric=8)  # CIELab
    with pytest.raises(ImageFileError, match="lab.tif.*CIELab"):
        read_image(tmp_path / "lab.tif")


def test_cmyk_with_alpha_cannot_be_kept(tmp_path, rng):
    cmyka = _random(rng, 8, 5)
    tifffile.imwrite(tmp_path / "ca.tif", cmyka, photometric="separated", extrasamples=["unassalpha"])
    with pytest.raises(ImageFileError, match="ca.tif.*CMYK"):
        read_image(tmp_path / "ca.tif", alpha="keep")
    img = read_image(tmp_path / "ca.tif")  # composite: coverage * alpha, paper shows through
    assert img.layout == "cmyk" and img.pixels.shape == (24, 33, 4)
    f = cmyka / 255
    np.testing.assert_allclose(img.pixels, f[..., :4] * f[..., 4:], atol=1e-6)


def test_bad_read_options(tmp_path, rng):
    path = _good_png(tmp_path, rng)
    with pytest.raises(ImageValueError, match="composite, keep, drop"):
        read_image(path, alpha="premultiply")
    with pytest.raises(ImageValueError, match="background"):
        read_image(path, background=(1, 2))


# ------------------------------------------------------------------------------------------------
# Writing: quantisation, atomicity, protection


def test_clipping_warning_counts_values(tmp_path):
    f = np.full((4, 5, 3), 0.5)
    f[0, 0, 0], f[1, 1, 1], f[2, 2, 2] = -0.1, 1.2, 7.0
    with pytest.warns(ClippingWarning, match="3 of 60 values") as record:
        write_image(tmp_path / "c.png", f)
    assert record[0].message.count == 3
    assert record[0].filename == __file__  # points at the caller
    px = _levels(read_image(tmp_path / "c.png").pixels, 8)
    assert px[0, 0, 0] == 0 and px[1, 1, 1] == 255 and px[2, 2, 2] == 255


@pytest.mark.parametrize("bits", [8, 16])
def test_values_a_rounding_step_outside_are_not_counted_as_clipped(tmp_path, bits):
    step = 1.0 / (2**bits - 1)
    f = np.full((2, 3), 0.5)
    f[0, 0], f[0, 1] = -0.49 * step, 1.0 + 0.49 * step  # round to 0 and to the top code anyway
    f[1, 0], f[1, 1] = -0.51 * step, 1.0 + 0.51 * step  # rounded, outside the codes: changed by the clip
    with pytest.warns(ClippingWarning, match="2 of 6 values"):
        write_image(tmp_path / "c.png", f, bit_depth=bits)
    px = _levels(read_image(tmp_path / "c.png").pixels, bits)
    assert px[0, 0] == px[1, 0] == 0 and px[0, 1] == px[1, 1] == 2**bits - 1
    f[1, 0], f[1, 1] = -1e-9, 1.0 + 1e-9
    with warnings.catch_warnings():
        warnings.simplefilter("error", ClippingWarning)  # nothing a code away: no warning
        write_image(tmp_path / "d.png", f, bit_depth=bits)


def test_quantisation_rounds_to_nearest(tmp_path):
    k = np.arange(256, dtype=np.float64)
    f = np.stack([(k - 0.49) / 255, (k + 0.49) / 255])[:, 1:-1]  # stays inside [0, 1]
    write_image(tmp_path / "r.png", f)
    np.testing.assert_array_equal(_levels(read_image(tmp_path / "r.png").pixels, 8), np.stack([k[1:-1]] * 2))


def test_nan_and_bad_arrays_refused(tmp_path):
    f = np.full((4, 4), 0.5)
    f[1, 1] = np.nan
    with pytest.raises(ImageValueError, match="NaN"):
        write_image(tmp_path / "n.png", f)
    with pytest.raises(ImageValueError, match="NaN"):
        write_image(tmp_path / "n.tif", f, bit_depth=32)
    with pytest.raises(ImageTypeError):
        write_image(tmp_path / "s.png", np.array([["a", "b"]]))
    with pytest.raises(ImageValueError, match="channels"):
        write_image(tmp_path / "c.png", np.zeros((4, 4, 2)))
    assert list(tmp_path.iterdir()) == []


def test_format_option_errors(tmp_path, rng):
    rgba = _random(rng, 8, 4)
    with pytest.raises(ImageValueError, match="JPEG cannot store 'rgba'"):
        write_image(tmp_path / "a.jpg", rgba)
    with pytest.raises(ImageValueError, match="bit_depth"):
        write_image(tmp_path / "a.jpg", rgba[..., :3], bit_depth=16)
    with pytest.raises(ImageValueError, match="WebP"):
        write_image(tmp_path / "a.webp", rgba, dpi=300)
    with pytest.raises(ImageValueError, match="mode"):
        write_image(tmp_path / "a.png", rgba[..., :3], mode="cmyk")
    with pytest.raises(ImageFileError, match=r"a\.xyz.*extension"):
        write_image(tmp_path / "a.xyz", rgba)
    write_image(tmp_path / "a.xyz", rgba, format="png")
    assert detect_format(tmp_path / "a.xyz") == "PNG"
    with pytest.raises(ImageFileError, match="does not exist"):
        write_image(tmp_path / "no" / "a.png", rgba)


def _temp_files(directory):
    return [p.name for p in directory.iterdir() if p.name.endswith(".tmp")]


def test_failed_encoder_leaves_target_untouched(tmp_path, rng, monkeypatch):
    target = tmp_path / "out.jpg"  # a format Pillow encodes (8-bit PNG goes through OpenCV)
    target.write_bytes(b"previous content")

    def broken_save(self, fp, *args, **kwargs):
        fp.write(b"\xff\xd8 half written")
        raise RuntimeError("encoder exploded")

    monkeypatch.setattr(Image.Image, "save", broken_save)
    with pytest.raises(ImageFileError, match="out.jpg.*encoder exploded"):
        write_image(target, _random(rng, 8, 3))
    assert target.read_bytes() == b"previous content"
    assert _temp_files(tmp_path) == []
    monkeypatch.undo()
    # a new file that fails is not created at all; tifffile and OpenCV paths too
    def disk_full(*args, **kwargs):
        raise OSError(28, "disk full")

    monkeypatch.setattr(tifffile, "imwrite", disk_full)
    with pytest.raises(ImageFileError, match="new.tif.*disk full"):
        write_image(tmp_path / "new.tif", _random(rng, 16, 3))
    import colorproc.deflate

    def no_deflate(*args, **kwargs):
        raise RuntimeError("deflate failed")

    monkeypatch.setattr(colorproc.deflate, "compress", no_deflate)
    with pytest.raises(ImageFileError, match="new16.png"):
        write_image(tmp_path / "new16.png", _random(rng, 16, 3))
    with pytest.raises(ImageFileError, match="new8.png"):
        write_image(tmp_path / "new8.png", _random(rng, 8, 3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.jpg"]


def test_failed_rename_leaves_no_temp_file(tmp_path, rng, monkeypatch):
    target = tmp_path / "out.tif"
    target.write_bytes(b"old")
    def refuse(*args):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(ImageFileError, match="out.tif"):
        write_image(target, _random(rng, 8, 3))
    assert target.read_bytes() == b"old" and _temp_files(tmp_path) == []


def test_write_replaces_existing_file_and_respects_umask(tmp_path, rng):
    target = tmp_path / "o.png"
    write_image(target, np.zeros((3, 3)))
    a = _random(rng, 8, 3)
    assert write_image(target, a) == str(target)
    np.testing.assert_array_equal(_levels(read_image(target).pixels, 8), a)
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
    with pytest.raises(ImageFileError, match="o.png.*already exists"):
        write_image(target, a, overwrite=False)


def test_protected_input_is_never_overwritten(tmp_path, rng):
    src = _good_png(tmp_path, rng, "input.png")
    before = src.read_bytes()
    img = read_image(src)
    with pytest.raises(ImageFileError, match="input.png.*protected"):
        write_image(src, img.pixels, protect=[src])
    with pytest.raises(ImageFileError, match="protected"):
        write_image(str(src), img.pixels, protect=str(src))  # a single path works too
    (tmp_path / "sub").mkdir()
    with pytest.raises(ImageFileError, match="protected"):  # same file by another spelling
        write_image(tmp_path / "sub" / ".." / "input.png", img.pixels, protect=[src])
    os.symlink(src, tmp_path / "link.png")
    with pytest.raises(ImageFileError, match="protected"):
        write_image(tmp_path / "link.png", img.pixels, protect=[src])
    os.link(src, tmp_path / "hard.png")
    with pytest.raises(ImageFileError, match="protected"):
        write_image(tmp_path / "hard.png", img.pixels, protect=[src])
    assert src.read_bytes() == before
    write_image(tmp_path / "output.png", img.pixels, protect=[src])  # another file is fine
    assert _temp_files(tmp_path) == []


def test_image_data_repr_is_short(tmp_path, rng):
    img = read_image(_good_png(tmp_path, rng))
    text = repr(img)
    assert "good.png" in text and "PNG" in text and len(text) < 300
    with pytest.raises(AttributeError):
        img.format = "JPEG"  # frozen
    assert img.shape == (64, 80, 3)


@pytest.mark.parametrize("channels, bits", [(3, 8), (1, 16), (4, 8)])
def test_png_strip_writer_equals_write_image(tmp_path, channels, bits):
    from colorproc.io import PngStripWriter

    rng = np.random.default_rng(5)
    img = rng.random((131, 77, channels)) if channels > 1 else rng.random((131, 77))
    write_image(tmp_path / "whole.png", img, bit_depth=bits, dpi=300, icc_profile=b"\x00" * 128)
    with PngStripWriter(tmp_path / "bands.png", 77, 131, channels, bits=bits, dpi=300,
                        icc_profile=b"\x00" * 128, compress_level=1) as w:
        for a in range(0, 131, 40):
            w.write_rows(img[a:a + 40])
        assert not (tmp_path / "bands.png").exists()  # it appears whole, at the end
    whole, bands = read_image(tmp_path / "whole.png"), read_image(tmp_path / "bands.png")
    np.testing.assert_array_equal(bands.pixels, whole.pixels)
    assert bands.dpi == whole.dpi and bands.icc_profile == whole.icc_profile
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bands.png", "whole.png"]


def test_png_strip_writer_leaves_nothing_when_aborted_or_short(tmp_path):
    from colorproc.io import PngStripWriter

    with pytest.raises(RuntimeError):
        with PngStripWriter(tmp_path / "a.png", 4, 4) as w:
            w.write_rows(np.zeros((2, 4, 3)))
            raise RuntimeError("the job failed")
    w = PngStripWriter(tmp_path / "b.png", 4, 4)
    w.write_rows(np.zeros((2, 4, 3), np.uint8))
    with pytest.raises(ImageValueError, match="2 of its 4 rows"):
        w.close()
    c = PngStripWriter(tmp_path / "c.png", 4, 4)
    with pytest.raises(ImageValueError, match="rows of shape"):
        c.write_rows(np.zeros((2, 5, 3)))
    c.abort()
    assert list(tmp_path.iterdir()) == []


def test_image_size_reads_the_header_only(tmp_path):
    from colorproc.io import image_size

    for name in ("a.png", "a.jpg", "a.tif", "a.bmp", "a.webp"):
        write_image(tmp_path / name, np.zeros((37, 53, 3)))
        assert image_size(tmp_path / name) == (37, 53), name
    (tmp_path / "notes.txt").write_text("not an image")
    assert image_size(tmp_path / "notes.txt") is None
    with pytest.raises(ImageFileError, match="is a directory"):
        image_size(tmp_path)


def _png_filter_bytes(path):
    """The filter type of each scanline of a PNG (its IDAT stream inflated)."""
    import struct
    import zlib

    with open(path, "rb") as fh:
        data = fh.read()
    pos, idat, width, height, bpp = 8, b"", 0, 0, 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            width, height, bits, ctype = struct.unpack(">IIBB", body[:10])
            bpp = {0: 1, 2: 3, 6: 4}[ctype] * bits // 8
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = 1 + width * bpp
    return [raw[i * stride] for i in range(height)]


@pytest.mark.parametrize("shape, dtype", [((40, 30), np.uint8), ((40, 30, 3), np.uint8), ((17, 23, 4), np.uint8),
                                          ((40, 30, 3), np.uint16), ((9, 5), np.uint16)])
def test_png_rows_are_filtered_and_read_back_exactly(tmp_path, shape, dtype):
    from PIL import Image

    from colorproc.io import PngStripWriter

    rng = np.random.default_rng(4)
    top = np.iinfo(dtype).max
    y, x = np.mgrid[0:shape[0], 0:shape[1]]
    smooth = (x * 5 + y * 3)[..., None] if len(shape) == 3 else x * 5 + y * 3
    img = np.clip((smooth + rng.integers(0, 9, shape)) * (top / 300.0), 0, top).astype(dtype)
    whole = tmp_path / "whole.png"
    colorproc_io.write_image(whole, img)
    assert set(_png_filter_bytes(whole)) == {2}  # Up
    with PngStripWriter(tmp_path / "strips.png", shape[1], shape[0], 1 if len(shape) == 2 else shape[2],
                        bits=8 * np.dtype(dtype).itemsize) as w:
        for a in range(0, shape[0], 7):
            w.write_rows(img[a:a + 7])
    for path in (whole, tmp_path / "strips.png"):
        if img.ndim == 2 or img.shape[2] == 3:  # (read_image composites an alpha channel)
            back = colorproc_io.read_image(path).pixels
            np.testing.assert_array_equal(np.rint(back * top).astype(dtype).reshape(img.shape), img)
        if dtype == np.uint8:
            with Image.open(path) as im:
                np.testing.assert_array_equal(np.asarray(im).reshape(img.shape), img)


def test_a_photo_png_is_about_pillows_size_and_a_halftone_is_unfiltered(tmp_path):
    import io as _io

    import skimage.data
    from PIL import Image

    photo = skimage.data.coffee()
    colorproc_io.write_image(tmp_path / "coffee.png", photo)
    buf = _io.BytesIO()
    Image.fromarray(photo).save(buf, "PNG")  # zlib level 6 and adaptive filters
    ours = os.path.getsize(tmp_path / "coffee.png")
    assert ours < 1.12 * len(buf.getvalue()), (ours, len(buf.getvalue()))  # unfiltered: 1.42x
    dots = (np.random.default_rng(0).random((64, 64)) > 0.5).astype(np.float32)
    colorproc_io.write_image(tmp_path / "dots.png", dots)
    assert set(_png_filter_bytes(tmp_path / "dots.png")) == {0}
