"""report.html and the pictures beside it (halftone.press.report_page, halftone.press.maps): the
page refers only to files of its folder, and a real browser (headless Chromium) shows every picture
and more than a blank page."""

import html.parser
import os
import subprocess

import numpy as np
import pytest

import colorproc as cp
from halftone.press.maps import BlockMeans, MAP_FILES, scielab_colours
from halftone.press.pipeline import print_preview
from halftone.press.report_page import verdict

from tests.helpers import chromium


class _Refs(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.links = [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a["src"])
        if tag in ("a", "link", "script") and (a.get("href") or a.get("src")):
            self.links.append(a.get("href") or a.get("src"))


def _photo(h=96, w=128):
    y, x = np.mgrid[0:h, 0:w] / float(max(h, w))
    img = np.stack([x, y, 1.0 - 0.5 * (x + y)], axis=-1) ** 0.8
    img[h // 3:h // 2, w // 4:w // 2] = (0.0, 0.9, 0.1)  # a green no CMYK press prints
    img[-12:] = (0.05, 0.02, 0.1)  # a navy, dark and saturated
    img[5:20, 70:120] = 0.6  # a grey any press prints
    return np.clip(img, 0, 1).astype(np.float32)


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    out = tmp_path_factory.mktemp("page") / "job"
    report = print_preview(_photo(), out, dpi=600, lpi=100, ppi=150, ink_limit=2.0)
    return out, report


def test_the_page_refers_only_to_the_files_beside_it(job):
    out, report = job
    text = (out / "report.html").read_text(encoding="utf-8")
    refs = _Refs()
    refs.feed(text)
    assert set(MAP_FILES) | {"preview.png", "loupe.png"} <= set(refs.images)
    for name in refs.images + refs.links:
        assert "/" not in name and ":" not in name, name  # no network, no other folder
        assert (out / name).is_file(), name
    assert "Seen from 300 mm, the simulated print differs from the image by" in text
    assert f"<b>{report['color_error']['mean']:.2f}</b>" in text
    for name in MAP_FILES:
        img = cp.read_image(out / name).pixels
        assert img.shape[:2] == ((96, 128) if name != "thumb-plates.png" else (96, 4 * 128 + 3 * 3)), name
    gamut = cp.read_image(out / "map-gamut.png").pixels
    green = (gamut[..., 1] > 0.9) & (gamut[..., 0] < 0.2)
    assert green[96 // 3 + 2:96 // 2 - 2, 128 // 4 + 2:128 // 2 - 2].mean() > 0.9  # the unprintable green
    assert green[5:20, 70:120].mean() < 0.05
    ink = cp.read_image(out / "map-ink.png").pixels
    red = (ink[..., 0] > 0.8) & (ink[..., 1] < 0.2)
    total = cp.read_image(out / "separation.tif").pixels.sum(axis=-1)  # 16-bit codes of the coverages
    at_limit = total >= 2.0 - 1e-3 - 1e-4  # within 0.001 of the limit, as the separation report counts
    assert red.sum() >= 100 and np.count_nonzero(red != at_limit) <= 0.01 * red.sum()  # red where it holds
    assert red.sum() == pytest.approx(report["ink"]["limit_report"]["pixels_over_limit"], rel=0.05)
    assert set(report["files"]) >= set(MAP_FILES) | {"report.html"}


def test_block_means_over_bands_and_the_colour_scale():
    rng = np.random.default_rng(0)
    img = rng.random((50, 37, 5)).astype(np.float32)
    blocks = BlockMeans(50, 37, 4, 5)
    for a in range(0, 50, 7):
        blocks.add(img[a:a + 7])
    expected = img[:48, :36].reshape(12, 4, 9, 4, 5).mean(axis=(1, 3))
    np.testing.assert_allclose(blocks.means, expected, atol=1e-6)
    colours = scielab_colours(np.array([0.0, 1.0, 12.0, 50.0, np.nan]))
    np.testing.assert_allclose(colours[0], 0.0)
    np.testing.assert_allclose(colours[2], colours[3])  # 12 and more: the last stop
    assert verdict(0.4) == "too small to see" and verdict(2.0).startswith("visible only side by side")
    assert verdict(10) == "obvious"



def test_chromium_shows_every_picture_of_the_page(job, tmp_path):
    exe = chromium()
    if exe is None:
        pytest.skip("no Chromium here (.ci/run installs Debian's chromium): the page is not tried in a browser")
    out, _ = job
    url = (out / "report.html").resolve().as_uri()
    dom = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={tmp_path / 'p'}",
                          "--virtual-time-budget=10000", "--dump-dom", url], capture_output=True, text=True,
                         timeout=120).stdout
    refs = _Refs()
    refs.feed(dom)
    assert refs.images and dom.count('data-loaded="yes"') == len(refs.images), dom[-2000:]
    shot = tmp_path / "page.png"
    subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={tmp_path / 'p'}",
                    "--hide-scrollbars", "--window-size=1280,1600", f"--screenshot={shot}", url],
                   capture_output=True, text=True, timeout=120)
    pixels = cp.read_image(shot).pixels
    assert pixels.shape[:2] == (1600, 1280)
    assert float(pixels.std()) > 0.1 and len(np.unique((pixels[::4, ::4] * 31).astype(int).reshape(-1, 3), axis=0)) > 200


def test_chromium_marks_a_picture_that_is_missing(job, tmp_path):
    exe = chromium()
    if exe is None:
        pytest.skip("no Chromium here (.ci/run installs Debian's chromium): the page is not tried in a browser")
    out, _ = job
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in os.listdir(out):
        if name != "map-ink.png":
            (copy / name).write_bytes((out / name).read_bytes())
    dom = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={tmp_path / 'p'}",
                          "--virtual-time-budget=10000", "--dump-dom", (copy / "report.html").as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    assert dom.count('data-loaded="no"') == 1 and 'alt="missing: map-ink.png"' in dom
