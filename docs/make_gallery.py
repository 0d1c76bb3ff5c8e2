"""Make the documentation's gallery: pictures computed by printkit itself, and the page that shows them.

Run from the repository root::

    python docs/make_gallery.py OUTDIR

(the documentation build runs it with ``OUTDIR = docs/_generated``). It writes the PNG pictures into
``OUTDIR/gallery/`` and the reStructuredText page ``OUTDIR/gallery.rst``, whose image paths are
relative to the page. The page has four sections:

1. Halftoning: every method of :data:`halftone.METHODS` on the same photograph and on the same grey
   ramp, AM and FM screens of a CMYK patch, and dithering to a three-colour palette.
2. Colour models: the channels of HSI, YIQ and CIELAB of a colour photograph, and histogram
   equalisation of its lightness only.
3. Rendering: every method of :func:`render3d.render_methods` on the bundled Cornell box.
4. Known failure cases, each beside the setting that avoids it, with one sentence on its cause.

Every picture is computed by the library when the script runs; the photographs are scikit-image's
bundled ``camera`` and ``astronaut``, and the scenes are the bundled Cornell box and small scenes
built here through render3d's public classes. Nothing is downloaded. A step that fails stops the
script with exit status 1 and one line on standard error naming the step (``--traceback`` shows
the whole traceback instead).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import ClassVar

import numpy as np

# the checkout's packages, also when another copy of printkit is installed
_ROOT = str(Path(__file__).resolve().parent.parent)
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

import colorproc
import halftone
import render3d
from render3d import Camera, DirectionalLight, Material, Mesh, PointLight, Scene, Sphere

# ----------------------------------------------------------------------------- what the page shows

#: Every halftone method, in the order of :data:`halftone.METHODS` (the gallery shows each once).
HALFTONE_METHODS: list[str] = [name for name, _, _ in halftone.method_catalog()]

#: Every rendering method, in the order of :func:`render3d.render_methods`.
RENDER_METHODS: list[str] = list(render3d.render_methods())

#: The bundled scene every rendering method draws.
RENDER_SCENE = "cornell-box"

#: Side of the halftone and colour tiles, and of the rendered tiles, in pixels.
TILE = 180
RENDER_SIZE = 160
#: Ramp strips: divisible by 2 and 3, so the pattern methods' enlarged outputs fit exactly.
RAMP_SIZE = (48, 240)  # (height, width)
#: Contact sheets: white gap between tiles, white strip under each tile for its label.
GAP = 8
LABEL_HEIGHT = 16
#: Limits the script holds itself to (a failure, not a silent crop, when a picture breaks them).
MAX_TILE_SIDE = 256
MAX_SHEET_WIDTH = 1200
MAX_TOTAL_BYTES = 5 * 1024 * 1024

#: The palette of the palette-dithering example (8-bit sRGB): black, white and a red.
PALETTE = [[0, 0, 0], [255, 255, 255], [200, 30, 30]]


def halftone_family(name: str) -> str:
    """The contact sheet a halftone method is shown on: ``"diffusion"``, ``"ordered"`` or ``"other"``."""
    if name in halftone.DIFFUSION_KERNELS or name in halftone.VARIABLE_METHODS:
        return "diffusion"
    if halftone.is_threshold_map_name(name):
        return "ordered"
    return "other"


#: The halftone contact sheets: (file stem, title, what the caption says about the methods).
HALFTONE_SHEETS = [
    ("diffusion", "Error diffusion",
     ("Error diffusion: each pixel takes the nearer of black and white and passes its error on to the "
      "pixels not yet visited, by each kernel's weights; Ostromoukhov's and Zhou-Fang's weights vary "
      "with the tone and their rows alternate direction.")),
    ("ordered", "Ordered dithering",
     ("Ordered dithering: each pixel is compared with its entry of a threshold map repeated over the "
      "page; dispersed maps (Bayer's) spread the dots of a tone apart, clustered and halftone maps "
      "group them into dots that grow with the tone.")),
    ("other", "Patterns, noise and search",
     ("Pixel-grid patterns replace each input pixel by a 2 x 2 or 3 x 3 pattern (shown here for an "
      "input two and three times smaller); white noise and a blue-noise mask give random thresholds; "
      "direct binary search moves dots while that lowers the difference from the input as the eye "
      "sees it.")),
]


def halftone_groups() -> list[tuple[str, list[str]]]:
    """``(file stem, methods)`` of each halftone contact sheet; together they hold every method once."""
    return [(stem, [m for m in HALFTONE_METHODS if halftone_family(m) == stem]) for stem, _, _ in HALFTONE_SHEETS]


def render_options(method: str) -> dict:
    """Keyword options of :func:`render3d.render` for ``method`` in the gallery: few samples and
    patches, so that the whole gallery renders in seconds."""
    if method == "raytrace":
        return {"spp": 8, "light_samples": 4}
    if method == "radiosity":
        return {"max_patches": 400}
    if method == "two-pass":
        return {"max_patches": 200, "gather": 64, "supersample": 1, "spp": 4, "light_samples": 4}
    return {"shadows": True}  # the visible-surface methods: shadow maps, as print-preview renders


#: The failure cases, in page order: (anchor, title), filled by :func:`failure_case`.
FAILURE_CASES: list[tuple[str, str]] = []
_FAILURE_MAKERS = []


def failure_case(anchor: str, title: str):
    """Register the decorated function as the maker of one failure case of the page."""
    def register(make):
        FAILURE_CASES.append((anchor, title))
        _FAILURE_MAKERS.append((anchor, title, make))
        return make
    return register


# ----------------------------------------------------------------------------- the page


class GalleryError(RuntimeError):
    """A step of the gallery failed; the message names the step."""


def rst_escape(text: str) -> str:
    """``text`` as literal reST inline text (the characters that start markup escaped)."""
    for char in "\\*`|_":
        text = text.replace(char, "\\" + char)
    return text


class Page:
    """The reST page being written: headings with one underline character per level, figures and
    tables. Headings must be unique on the page (Sphinx makes a target of each)."""

    UNDERLINES: ClassVar[dict[int, str]] = {0: "=", 1: "-", 2: "~"}

    def __init__(self):
        self.lines: list[str] = []
        self.headings: set[str] = set()

    def heading(self, title: str, level: int) -> None:
        if title in self.headings:
            raise GalleryError(f"heading {title!r} is on the page twice")
        self.headings.add(title)
        self.lines += [title, self.UNDERLINES[level] * len(title), ""]

    def label(self, name: str) -> None:
        """An explicit target for the heading that follows (``:ref:`name``` links to it)."""
        self.lines += [f".. _{name}:", ""]

    def paragraph(self, text: str) -> None:
        self.lines += [text, ""]

    def figure(self, path: str, alt: str, caption: str) -> None:
        self.lines += [f".. figure:: {path}", f"   :alt: {alt}", "", f"   {caption}", ""]

    def table(self, header: list[str], rows: list[list[str]], widths: list[int]) -> None:
        self.lines += [".. list-table::", "   :header-rows: 1", f"   :widths: {' '.join(map(str, widths))}", ""]
        for row in [header, *rows]:
            for k, cell in enumerate(row):
                self.lines.append((("   * - " if k == 0 else "     - ") + cell).rstrip())
        self.lines.append("")

    def text(self) -> str:
        return "\n".join(self.lines).rstrip() + "\n"


class Gallery:
    """The output folder: pictures under ``gallery/``, checked against the size limits."""

    def __init__(self, outdir: Path):
        self.outdir = outdir
        self.images = outdir / "gallery"
        self.images.mkdir(parents=True, exist_ok=True)
        self.written: list[Path] = []

    def save(self, stem: str, sheet) -> str:
        """Write a contact sheet (bool: 1-bit; floats in [0, 1]) as ``gallery/<stem>.png``; the path
        relative to the page."""
        sheet = np.asarray(sheet)
        if sheet.shape[1] > MAX_SHEET_WIDTH:
            raise GalleryError(f"{stem}.png is {sheet.shape[1]} px wide, over the {MAX_SHEET_WIDTH} px of a sheet")
        path = self.images / f"{stem}.png"
        if path in self.written:
            raise GalleryError(f"{stem}.png is written twice")
        colorproc.write_image(path, sheet)
        self.written.append(path)
        return f"gallery/{stem}.png"

    def total_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.written)


# ----------------------------------------------------------------------------- pictures


def _as_rgb(tile) -> np.ndarray:
    """A tile (bool, grey or RGB) as float32 RGB in [0, 1]."""
    tile = np.asarray(tile)
    tile = tile.astype(np.float32) if tile.dtype == bool else np.clip(tile.astype(np.float32), 0.0, 1.0)
    return np.repeat(tile[..., None], 3, axis=2) if tile.ndim == 2 else tile


def contact_sheet(tiles, labels, columns: int):
    """The ``tiles`` (all the same size) in rows of ``columns``, each with its label written under
    it. A sheet of bool tiles is bool (written as a 1-bit PNG), of grey tiles grey, else RGB."""
    import cv2

    tiles = [np.asarray(t) for t in tiles]
    sizes = {t.shape[:2] for t in tiles}
    if len(sizes) != 1 or len(labels) != len(tiles):
        raise GalleryError(f"contact sheet: tiles of sizes {sorted(sizes)} for {len(labels)} labels")
    h, w = sizes.pop()
    if max(h, w) > MAX_TILE_SIDE:
        raise GalleryError(f"contact sheet: tiles of {w} x {h} px, over the {MAX_TILE_SIDE} px of a tile")
    bilevel = all(t.dtype == bool for t in tiles)
    grey = all(t.ndim == 2 for t in tiles)
    rows = math.ceil(len(tiles) / columns)
    cell_h = h + LABEL_HEIGHT
    sheet = np.ones((rows * cell_h + (rows - 1) * GAP, columns * w + (columns - 1) * GAP, 3), np.float32)
    text = np.full(sheet.shape[:2], 255, np.uint8)  # OpenCV writes text into 8-bit images only
    font = cv2.FONT_HERSHEY_SIMPLEX
    for k, (tile, label) in enumerate(zip(tiles, labels)):
        row, col = divmod(k, columns)
        y, x = row * (cell_h + GAP), col * (w + GAP)
        sheet[y:y + h, x:x + w] = _as_rgb(tile)
        scale = 0.4
        while cv2.getTextSize(label, font, scale, 1)[0][0] > w - 4 and scale > 0.25:
            scale -= 0.02
        cv2.putText(text, label, (x + 2, y + h + 12), font, scale, 0, 1, cv2.LINE_8 if bilevel else cv2.LINE_AA)
    sheet = np.minimum(sheet, (text.astype(np.float32) / 255.0)[..., None])
    if bilevel:
        return sheet[..., 0] > 0.5
    return sheet[..., 0] if grey else sheet


def _resize(image, size: tuple[int, int]) -> np.ndarray:
    """``image`` (float) resized to ``size`` = (height, width) by area averaging (OpenCV)."""
    import cv2

    return cv2.resize(np.asarray(image, np.float32), (size[1], size[0]), interpolation=cv2.INTER_AREA)


def grey_photo(size: int) -> np.ndarray:
    """scikit-image's ``camera`` (512 x 512), its middle 384 x 384, at ``size`` x ``size``, float64."""
    from skimage import data

    crop = data.camera()[40:424, 64:448].astype(np.float32) / 255.0
    return np.ascontiguousarray(np.clip(_resize(crop, (size, size)), 0.0, 1.0), dtype=np.float64)


def colour_photo(size: int) -> np.ndarray:
    """scikit-image's ``astronaut`` (512 x 512 sRGB) at ``size`` x ``size``, float64 in [0, 1]."""
    from skimage import data

    img = data.astronaut().astype(np.float32) / 255.0
    return np.ascontiguousarray(np.clip(_resize(img, (size, size)), 0.0, 1.0), dtype=np.float64)


def colour_patch(size: int) -> np.ndarray:
    """A small patch of ``astronaut`` (the face and the flag on the sleeve), ``size`` x ``size``."""
    from skimage import data

    img = data.astronaut()[40:200, 150:310].astype(np.float32) / 255.0
    return np.ascontiguousarray(np.clip(_resize(img, (size, size)), 0.0, 1.0), dtype=np.float64)


def grey_ramp(height: int, width: int) -> np.ndarray:
    """A horizontal ramp of encoded grey from black (left) to white (right)."""
    return np.ascontiguousarray(np.tile(np.linspace(0.0, 1.0, width), (height, 1)))


def _input_tile(image) -> np.ndarray:
    """A grey input as a tile (float32)."""
    return np.asarray(image, np.float32)


def halftone_of(image, method: str) -> np.ndarray:
    """``method`` applied to ``image``; the pattern methods, which enlarge their input ``n`` times,
    get the input ``n`` times smaller so that every result has the input's size."""
    enlarge = {"pattern2": 2, "pattern3": 3}.get(method, 1)
    src = image if enlarge == 1 else np.ascontiguousarray(_resize(image, (image.shape[0] // enlarge,
                                                                         image.shape[1] // enlarge)),
                                                          dtype=np.float64)
    out = halftone.dither(src, method)
    if out.shape != image.shape or out.dtype != bool:
        raise GalleryError(f"halftone {method!r} gave {out.dtype} {out.shape} for a {image.shape} input")
    return out


def overprint(plates) -> np.ndarray:
    """Four bool plates (True = paper) of C, M, Y, K printed with ideal inks: each of C, M, Y takes
    away one of red, green and blue, K all three. Float RGB."""
    ink = ~np.asarray(plates, bool)
    rgb = np.stack([~ink[..., 0], ~ink[..., 1], ~ink[..., 2]], axis=-1)
    return (rgb & ~ink[..., 3:4]).astype(np.float32)


def tinted_plate(plate, colour) -> np.ndarray:
    """One bool plate (True = paper) with its ink drawn in ``colour`` (RGB) on white."""
    out = np.ones(plate.shape + (3,), np.float32)
    out[~plate] = colour
    return out


def encoded(result, exposure=None) -> np.ndarray:
    """A render's linear image exposed (by ``exposure``, or automatically over the pixels that see
    geometry: :func:`render3d.tonemap.auto_exposure`) and sRGB-encoded."""
    from render3d.tonemap import auto_exposure, encode

    if exposure is None:
        exposure = auto_exposure(result.image, result.primitive_id >= 0)
    return encode(result.image, exposure)


def exposure_of(result) -> float:
    from render3d.tonemap import auto_exposure

    return auto_exposure(result.image, result.primitive_id >= 0)


def eye_average(halftone_image, sigma: float = 3.0) -> np.ndarray:
    """A bi-level image as the eye averages it from afar: blurred in linear light, encoded again."""
    import cv2

    light = colorproc.srgb_to_linear(np.asarray(halftone_image, np.float32))
    blurred = cv2.GaussianBlur(np.asarray(light, np.float32), (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    return np.asarray(colorproc.linear_to_srgb(np.clip(blurred, 0.0, 1.0)), np.float32)


# ----------------------------------------------------------------------------- section 1: halftoning


def section_halftoning(page: Page, gallery: Gallery) -> None:
    page.heading("Halftoning", 1)
    page.paragraph(
        "Every method of ``halftone.METHODS``, through ``halftone.dither(image, method)``, on the same "
        f"{TILE} x {TILE} grey photograph (scikit-image's ``camera``) and on the same grey ramp. The "
        "pictures are shown one image pixel to one screen pixel: a browser zoom other than 100 % "
        "resamples the dots and adds patterns of its own.")
    photo = grey_photo(TILE)
    catalog = {name: (text, aliases) for name, text, aliases in halftone.method_catalog()}
    titles = {stem: (title, caption) for stem, title, caption in HALFTONE_SHEETS}

    page.heading("Every method on one photograph", 2)
    for stem, names in halftone_groups():
        with step(f"halftone sheet {stem!r}"):
            tiles = [halftone_of(photo, m) for m in names]
            sheet = contact_sheet([_input_tile(photo)] + tiles, ["input (grey)"] + names, columns=4)
            path = gallery.save(f"halftone-{stem}", sheet)
        title, caption = titles[stem]
        page.figure(path, f"{title}: " + ", ".join(names),
                    f"{caption} The first tile is the grey input; the others are 1-bit.")

    with step("halftone ramp sheet"):
        ramp = grey_ramp(*RAMP_SIZE)
        strips = [_input_tile(ramp)] + [halftone_of(ramp, m) for m in HALFTONE_METHODS]
        sheet = contact_sheet(strips, ["input: grey 0 to 1"] + HALFTONE_METHODS, columns=3)
        path = gallery.save("halftone-ramp", sheet)
    page.heading("Every method on a grey ramp", 2)
    page.figure(path, "a grey ramp halftoned by every method",
                "A ramp from black to white, halftoned by every method: how each one renders every tone, "
                "and where its textures change with the tone.")

    page.heading("The methods", 2)
    rows = [[f"``{name}``", rst_escape(catalog[name][0]), ", ".join(f"``{a}``" for a in catalog[name][1])]
            for name in HALFTONE_METHODS]
    page.table(["Method", "What it does", "Also called"], rows, [20, 60, 20])

    with step("AM and FM screens"):
        patch = colour_patch(TILE)
        cmyk = np.clip(colorproc.rgb_to_cmyk(patch, gcr=0.5), 0.0, 1.0)
        am = halftone.screen_cmyk(cmyk, dpi=600, lpi=75)
        fm_blue = halftone.screen_cmyk_fm(cmyk, "blue-noise")
        fm_diffusion = halftone.screen_cmyk_fm(cmyk, "error-diffusion")
        for plates in (am, fm_blue, fm_diffusion):
            if plates.dtype != bool or plates.shape != cmyk.shape:
                raise GalleryError(f"a screen gave {plates.dtype} {plates.shape} for {cmyk.shape} coverages")
        sheet = contact_sheet([patch, overprint(am), overprint(fm_blue), overprint(fm_diffusion)],
                              ["input", "AM 600 dpi, 75 lpi", "FM blue noise", "FM error diffusion"], columns=4)
        screens_path = gallery.save("screens", sheet)
        inks = {"C": (0.0, 0.63, 0.89), "M": (0.9, 0.0, 0.5), "Y": (1.0, 0.9, 0.0), "K": (0.0, 0.0, 0.0)}
        plates_sheet = contact_sheet([tinted_plate(am[..., k], colour) for k, colour in enumerate(inks.values())],
                                     [f"AM plate {name}" for name in inks], columns=4)
        plates_path = gallery.save("screens-am-plates", plates_sheet)
    page.heading("AM and FM screens", 2)
    page.figure(screens_path, "a colour patch screened by AM and FM screens",
                "A patch of scikit-image's ``astronaut`` separated into CMYK (``colorproc.rgb_to_cmyk``, half "
                "of the grey component to black) "
                "and screened: AM screens at 15, 75, 0 and 45 degrees (``halftone.screen_cmyk``), FM "
                "screens with a blue-noise mask and with Ostromoukhov's error diffusion "
                "(``halftone.screen_cmyk_fm``); the plates are overprinted here with ideal inks, each of "
                "cyan, magenta and yellow taking away one of red, green and blue and black all three.")
    page.figure(plates_path, "the four AM plates",
                "The four AM plates of the patch, each in its ink: the dots of each plate lie on its "
                "own rotated grid, so together they form rosettes.")

    with step("palette dithering"):
        photo_rgb = colour_photo(TILE)
        tiles = [photo_rgb]
        labels = ["input"]
        for method, space in (("fs", "linear"), ("fs", "lab"), ("o8x8", "linear")):
            out = halftone.dither(photo_rgb, method, palette=PALETTE, space=space)
            if out.shape != photo_rgb.shape:
                raise GalleryError(f"palette dither {method!r} gave the shape {out.shape}")
            tiles.append(out)
            labels.append(f"{method}, space={space}")
        path = gallery.save("palette", contact_sheet(tiles, labels, columns=4))
    page.heading("Dithering to a palette", 2)
    page.figure(path, "a colour photograph dithered to black, white and red",
                "scikit-image's ``astronaut`` dithered to three colours, black, white and a red "
                "(``halftone.dither(rgb, method, palette=...)``): Floyd-Steinberg measuring the nearest "
                "colour and the error in linear light and in CIELAB, and the 8 x 8 Bayer map in linear "
                "light.")


# ----------------------------------------------------------------------------- section 2: colour models


#: The channels shown: (space, channel index, label, how the values map to grey).
CHANNELS = [
    ("hsi", 0, "HSI: H", (0.0, 1.0)), ("hsi", 1, "HSI: S", (0.0, 1.0)), ("hsi", 2, "HSI: I", (0.0, 1.0)),
    ("yiq", 0, "YIQ: Y", (0.0, 1.0)), ("yiq", 1, "YIQ: I", None), ("yiq", 2, "YIQ: Q", None),
    ("lab", 0, "CIELAB: L*", (0.0, 100.0)), ("lab", 1, "CIELAB: a*", None), ("lab", 2, "CIELAB: b*", None),
]


def section_colour(page: Page, gallery: Gallery) -> None:
    page.heading("Colour models", 1)
    photo = colour_photo(TILE)
    with step("colour channels"):
        tiles, labels = [], []
        converted = {space: colorproc.convert(photo, "rgb", space) for space in ("hsi", "yiq", "lab")}
        for k, (space, channel, label, span) in enumerate(CHANNELS):
            if k % 3 == 0:
                tiles.append(photo)
                labels.append("input (sRGB)")
            values = converted[space][..., channel]
            if span is None:  # a signed channel: 0 at mid-grey, the largest magnitude at black / white
                top = float(np.max(np.abs(values))) or 1.0
                span = (-top, top)
            tiles.append(_as_rgb((values - span[0]) / (span[1] - span[0])))
            labels.append(label)
        path = gallery.save("colour-channels", contact_sheet(tiles, labels, columns=4))
    page.heading("Channels of HSI, YIQ and CIELAB", 2)
    page.figure(path, "the channels of HSI, YIQ and CIELAB of a photograph",
                "scikit-image's ``astronaut`` through ``colorproc.convert(image, \"rgb\", space)``, one "
                "channel per tile in grey: hue H (0 to 1 of a turn, starting at red), saturation S and "
                "intensity I of HSI; luminance Y and the chroma channels I and Q of YIQ; lightness L* "
                "(0 to 100) and the opponent channels a* and b* of CIELAB. The signed channels (I, Q, "
                "a*, b*) are mid-grey at 0, and black and white at the largest magnitude in this picture.")

    with step("histogram equalisation"):
        tiles = [photo]
        labels = ["input"]
        for space, label in (("yiq", "equalize, Y of YIQ"), ("lab", "equalize, L* of CIELAB"),
                             ("rgb", "equalize, R, G, B each")):
            out = colorproc.equalize(photo, space)
            if out.shape != photo.shape:
                raise GalleryError(f"equalize({space!r}) gave the shape {out.shape}")
            tiles.append(out)
            labels.append(label)
        path = gallery.save("equalize", contact_sheet(tiles, labels, columns=4))
    page.heading("Histogram equalisation", 2)
    page.figure(path, "histogram equalisation of the lightness only, and of each channel",
                "``colorproc.equalize(image, space)``: equalising the luminance Y of YIQ or the lightness "
                "L* of CIELAB spreads the tones and keeps each pixel's chromaticity; equalising R, G and "
                "B each on its own shifts the hues.")


# ----------------------------------------------------------------------------- section 3: rendering


def section_rendering(page: Page, gallery: Gallery) -> None:
    from render3d.render import method_catalog

    page.heading("Rendering", 1)
    scene = render3d.flatten(render3d.scenes.load(RENDER_SCENE))
    tiles, labels = [], []
    for method in RENDER_METHODS:
        with step(f"render {method!r}"):
            result = render3d.render(scene, RENDER_SIZE, RENDER_SIZE, method=method, **render_options(method))
            tiles.append(encoded(result))
            labels.append(method)
    with step("render sheet"):
        path = gallery.save("render-methods", contact_sheet(tiles, labels, columns=4))
    page.heading("Every method on the Cornell box", 2)
    page.figure(path, "the Cornell box by every rendering method",
                f"The bundled ``{RENDER_SCENE}`` scene at {RENDER_SIZE} x {RENDER_SIZE} pixels through "
                "``render3d.render(scene, w, h, method=m)`` for every method. The visible-surface "
                "methods (z-buffer to ray casting) find the same surface at each pixel centre and shade "
                "it with the illumination model and shadow maps; the A-buffer also antialiases the "
                "edges. Ray tracing (8 samples a pixel), radiosity (400 patches) and the two-pass "
                "method compute light in physical units. Each picture is exposed on its own: the 99th "
                "percentile of its lit pixels maps to white (``render3d.tonemap``).")
    catalog = {name: (text, aliases) for name, text, aliases in method_catalog()}
    rows = [[f"``{m}``", rst_escape(catalog[m][0]), ", ".join(f"``{a}``" for a in catalog[m][1])]
            for m in RENDER_METHODS]
    page.table(["Method", "What it does", "Also called"], rows, [15, 65, 20])


# ----------------------------------------------------------------------------- section 4: failure cases


def _quad(corners, material=0, uvs=None) -> Mesh:
    """A quadrilateral from four corners, counter-clockwise seen from the side its normal points to."""
    return Mesh(vertices=np.asarray(corners, float), faces=[[0, 1, 2], [2, 3, 0]], material=material, uvs=uvs)


def _box(centre, half, material=0) -> Mesh:
    """An axis-aligned box, each face its own four corners (so that its edges stay sharp), wound
    outwards."""
    c, h = np.asarray(centre, float), np.asarray(half, float)
    vertices, faces = [], []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for sign in (-1.0, 1.0):
            corners = []
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis], p[u], p[v] = sign, a * sign, b
                corners.append(c + p * h)
            n = len(vertices)
            vertices += corners
            faces += [[n, n + 1, n + 2], [n + 2, n + 3, n]]
    return Mesh(vertices=np.array(vertices), faces=faces, material=material)


def cyclic_bars_scene() -> Scene:
    """Three long bars in a triangle, each lying over the next at one end and under it at the other:
    no order of the three whole polygons draws them right."""
    meshes = []
    for k in range(3):
        angle = 2 * math.pi * k / 3
        along = np.array([math.cos(angle), math.sin(angle)])
        across = np.array([-along[1], along[0]])
        centre = -0.5 * across
        ends = [centre - 1.6 * along, centre + 1.6 * along]
        depth = [-3.3, -2.7]  # the bar rises from one end to the other
        corners = [np.r_[ends[0] - 0.25 * across, depth[0]], np.r_[ends[1] - 0.25 * across, depth[1]],
                   np.r_[ends[1] + 0.25 * across, depth[1]], np.r_[ends[0] + 0.25 * across, depth[0]]]
        meshes.append(_quad(corners, material=k))
    materials = [Material(diffuse=c, ambient=c) for c in ([0.9, 0.2, 0.2], [0.2, 0.75, 0.25], [0.25, 0.35, 0.95])]
    return Scene(camera=Camera.look_at([0, 0, 4], [0, 0, -3], fov=40, near=0.5, far=50), meshes=meshes,
                 materials=materials, lights=[DirectionalLight([0.3, -0.2, -1.0])], ambient=0.3,
                 background=[1.0, 1.0, 1.0])


@failure_case("painter-cycle", "Painter's algorithm and cyclic overlap")
def case_painter(gallery: Gallery):
    scene = render3d.flatten(cyclic_bars_scene())
    right = render3d.render(scene, RENDER_SIZE, RENDER_SIZE, method="painter")
    wrong = render3d.render(scene, RENDER_SIZE, RENDER_SIZE, method="painter", split=False)
    k = exposure_of(right)
    sheet = contact_sheet([encoded(wrong, k), encoded(right, k)],
                          ["painter, split=False", "painter (splits)"], columns=2)
    return gallery.save("fail-painter", sheet), (
        "Three bars each lie over the next at one end and under it at the other, so sorting whole "
        "polygons by depth (``split=False``) must draw one of them wrongly on top; the painter's "
        "algorithm as ``render3d`` runs it detects the cycle and splits a polygon, which draws it right.")


def z_fighting_scene() -> Scene:
    """Two large floors 0.1 mm apart (red below, blue above) seen from a tilted camera with a near
    plane of 1 cm and a far plane of 1 km."""
    def floor(height, material):
        s = 30.0
        return _quad([[-s, height, s], [s, height, s], [s, height, -s], [-s, height, -s]], material)

    return Scene(camera=Camera.look_at([0, 3, 4], [0, 0, -8], up=[0.4, 1, 0], fov=50, near=0.01, far=1000),
                 meshes=[floor(0.0, 0), floor(1e-4, 1)],
                 materials=[Material(diffuse=[0.9, 0.25, 0.2]), Material(diffuse=[0.25, 0.4, 0.95])],
                 lights=[DirectionalLight([0.3, -1.0, -0.4])], ambient=0.25, background=[0.85, 0.9, 1.0])


@failure_case("z-fighting", "Z-fighting")
def case_z_fighting(gallery: Gallery):
    scene = render3d.flatten(z_fighting_scene())
    wrong = render3d.render(scene, RENDER_SIZE, RENDER_SIZE, method="zbuffer")
    right = render3d.render(scene, RENDER_SIZE, RENDER_SIZE, method="zbuffer", reversed_z=True)
    if not np.isin(wrong.primitive_id, [0, 1]).any():
        raise GalleryError("the z-fighting scene shows no z-fighting")
    k = exposure_of(right)
    sheet = contact_sheet([encoded(wrong, k), encoded(right, k)], ["zbuffer", "zbuffer, reversed_z=True"],
                          columns=2)
    return gallery.save("fail-z-fighting", sheet), (
        "A blue floor lies 0.1 mm above a red one: near the eye the depth buffer tells them apart, "
        "but with a near plane of 1 cm its float32 steps, which grow with the distance, become "
        "larger than that gap, so farther away the two floors round to the same depth, at some "
        "pixels first and then at all, and the red one, drawn first, shows through; reversed-Z depth "
        "(``reversed_z=True``), whose float32 steps shrink with the distance, keeps them apart.")


def shadow_scene(light_intensity: float = 1.0) -> Scene:
    """A box and a ball standing on a floor, lit from the right by a point light."""
    floor = _quad([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]])
    return Scene(camera=Camera.look_at([0.5, -5.0, 4.0], [0.0, 0.3, 0.0], up=[0, 0, 1], fov=45, near=0.1, far=100),
                 meshes=[floor, _box([-0.6, 0.2, 0.5], [0.5, 0.5, 0.5])], spheres=[Sphere([1.0, -0.4, 0.45], 0.45)],
                 materials=[Material(diffuse=0.8, ambient=1.0)],
                 lights=[PointLight([2.5, -1.5, 1.2], intensity=light_intensity)], ambient=0.1)


@failure_case("shadow-acne", "Shadow acne")
def case_shadow_map(gallery: Gallery):
    from render3d.shadows import DEFAULT_SHADOW_BIAS

    scene = render3d.flatten(shadow_scene())
    size, res = RENDER_SIZE, 128
    runs = [((0.0, 0.0), "shadow_bias=(0, 0)"), (None, f"default shadow_bias {DEFAULT_SHADOW_BIAS}")]
    results = [render3d.render(scene, size, size, shadows=True, shadow_resolution=res, shadow_bias=bias)
               for bias, _ in runs]
    k = exposure_of(results[1])
    sheet = contact_sheet([encoded(r, k) for r in results], [label for _, label in runs], columns=2)
    return gallery.save("fail-shadow-map", sheet), (
        "A shadow map keeps one depth seen from the light per texel, so without a bias "
        "(``shadow_bias=(0, 0)``) a lit surface is compared with its own depth sampled a little "
        "away and shadows itself in stripes (shadow acne); the default bias of half a texel plus "
        "the depth change of the surface's slope across the texel removes them.")


@failure_case("ray-offset", "Self-shadowing of spawned rays")
def case_ray_offset(gallery: Gallery):
    scene = render3d.flatten(shadow_scene(light_intensity=25.0))  # the ray tracer's light falls off as 1 / d^2
    results = [render3d.render(scene, RENDER_SIZE, RENDER_SIZE, method="raytrace", max_depth=0, offset=offset)
               for offset in ("none", "ulp")]
    k = exposure_of(results[1])
    sheet = contact_sheet([encoded(r, k) for r in results], ["raytrace, offset='none'", "raytrace, offset='ulp'"],
                          columns=2)
    return gallery.save("fail-ray-offset", sheet), (
        "The same scene ray-traced: a shadow ray started at the hit point itself "
        "(``offset=\"none\"``), which is rounded to floating point, often starts just under the "
        "surface and hits it, darkening lit points at random; starting it a few units in the last "
        "place off the surface along its normal (``offset=\"ulp\"``, the default) does not.")


def highlight_scene() -> Scene:
    """One large square of two triangles, shiny, with a point light just above it, off its middle."""
    floor = _quad([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]])
    return Scene(camera=Camera.look_at([0, -5, 4], [0, 0, 0], up=[0, 0, 1], fov=45, near=0.1, far=100),
                 meshes=[floor], materials=[Material(diffuse=0.5, specular=0.6, shininess=40)],
                 lights=[PointLight([0.6, 0.4, 1.0])], ambient=0.1)


@failure_case("gouraud-highlight", "Gouraud shading misses a highlight")
def case_gouraud(gallery: Gallery):
    scene = render3d.flatten(highlight_scene())
    results = [render3d.render(scene, RENDER_SIZE, RENDER_SIZE, shading=mode) for mode in ("flat", "gouraud", "phong")]
    k = exposure_of(results[2])
    sheet = contact_sheet([encoded(r, k) for r in results], ["flat", "gouraud", "phong"], columns=3)
    return gallery.save("fail-gouraud", sheet), (
        "A light just above a square of two triangles: flat shading evaluates the illumination "
        "model once per triangle, at its centre, and Gouraud shading only at the four corners, far "
        "from the light, so both miss the highlight and the bright pool under the light that Phong "
        "shading, which evaluates the model at every pixel, shows.")


def texture_scene(texture: str) -> Scene:
    """A long plane with a checkerboard texture repeated 16 times across and 80 times along it."""
    plane = _quad([[-20, 0, 0], [20, 0, 0], [20, 200, 0], [-20, 200, 0]],
                  uvs=[[0, 0], [16, 0], [16, 80], [0, 80]])
    return Scene(camera=Camera.look_at([0, -2, 1.5], [0, 10, 0], up=[0, 0, 1], fov=60, near=0.1, far=500),
                 meshes=[plane], materials=[Material(diffuse=0.8, ambient=1.0, texture=texture)],
                 lights=[DirectionalLight([0.0, 0.0, -1.0])], ambient=0.2, background=[0.85, 0.9, 1.0])


@failure_case("texture-aliasing", "Texture aliasing")
def case_texture(gallery: Gallery):
    with tempfile.TemporaryDirectory() as folder:
        texture = os.path.join(folder, "checker.png")
        squares = (np.add.outer(np.arange(64) // 8, np.arange(64) // 8) % 2).astype(bool)
        colorproc.write_image(texture, squares)
        scene = render3d.flatten(texture_scene(texture))
        filters = ("nearest", "bilinear", "trilinear")
        results = [render3d.render(scene, RENDER_SIZE, RENDER_SIZE, textures=f) for f in filters]
    k = exposure_of(results[2])
    sheet = contact_sheet([encoded(r, k) for r in results], [f"textures='{f}'" for f in filters], columns=3)
    return gallery.save("fail-texture", sheet), (
        "A checkerboard seen at a grazing angle: far away many squares fall into one pixel, and "
        "reading one texel (``nearest``) or four (``bilinear``) at the pixel's centre gives false, "
        "wavy patterns (moire), while the mipmap (``trilinear``, the default) averages the texels "
        "the pixel covers into grey.")


@failure_case("radiosity-mesh", "Radiosity on coarse patches")
def case_radiosity(gallery: Gallery):
    scene = render3d.flatten(render3d.scenes.load(RENDER_SCENE))
    runs = [({"max_patches": 30, "initial_patches": 30, "max_rounds": 0}, "30 patches"),
            ({"max_patches": 120, "initial_patches": 120, "max_rounds": 0}, "120 patches"),
            ({"max_patches": 600}, "600 patches, adaptive")]
    results = [render3d.render(scene, RENDER_SIZE, RENDER_SIZE, method="radiosity", **options) for options, _ in runs]
    k = exposure_of(results[2])
    sheet = contact_sheet([encoded(r, k) for r in results], [label for _, label in runs], columns=3)
    return gallery.save("fail-radiosity", sheet), (
        "Radiosity gives each patch one value, so on a coarse uniform mesh the light varies in large "
        "steps and the boxes' shadows and the wall colours bleeding onto them are smeared across "
        "whole patches; more patches, placed where the light changes (adaptive subdivision, the "
        "default), resolve them.")


@failure_case("bayer-crosshatch", "Ordered dithering's cross-hatching")
def case_bayer(gallery: Gallery):
    ramp = grey_ramp(60, 240)
    methods = ["o8x8", "o4x4", "blue-noise", "floyd-steinberg"]
    sheet = contact_sheet([_input_tile(ramp)] + [halftone_of(ramp, m) for m in methods],
                          ["input"] + methods, columns=1)
    return gallery.save("fail-bayer", sheet), (
        "Bayer's dispersed maps give every tone a regular pattern of the period of the map, so a "
        "smooth ramp turns into a sequence of cross-hatched textures with visible steps between them; "
        "a blue-noise mask or error diffusion spreads the dots without a period.")


@failure_case("worms", "Error-diffusion worms")
def case_worms(gallery: Gallery):
    tiles, labels = [], []
    for tone in (0.96, 0.04):
        flat = np.full((TILE, TILE), tone)
        for method in ("floyd-steinberg", "ostromoukhov"):
            tiles.append(halftone_of(flat, method))
            labels.append(f"{method}, grey {tone:.2f}")
    sheet = contact_sheet(tiles, labels, columns=4)
    return gallery.save("fail-worms", sheet), (
        "On a flat near-white or near-black tone Floyd-Steinberg's fixed weights line the rare dots "
        "up into chains (worms); Ostromoukhov's weights, which change with the tone, and his rows "
        "in alternating directions scatter them evenly.")


@failure_case("gamma", "Error diffusion in encoded values")
def case_gamma(gallery: Gallery):
    ramp = grey_ramp(*RAMP_SIZE)
    encoded_fs = halftone.dither(ramp, "floyd-steinberg")
    linear_fs = halftone.dither(ramp, "floyd-steinberg", linear=True)
    tiles = [_input_tile(ramp), encoded_fs, eye_average(encoded_fs), linear_fs, eye_average(linear_fs)]
    labels = ["input", "floyd-steinberg", "the same, averaged", "floyd-steinberg, linear=True", "the same, averaged"]
    sheet = contact_sheet(tiles, labels, columns=1)
    return gallery.save("fail-gamma", sheet), (
        "The input's values are sRGB-encoded, so diffusing the error in them (the default) gives a "
        "mid grey of value 0.5, about 21 % of white's light, 50 % white dots, and the halftone "
        "averaged as the eye does (blurred in linear light, shown under it) is much lighter than the "
        "input; diffusing in linear light (``linear=True``) keeps each tone's light.")


@failure_case("moire", "Moire of AM screens at close angles")
def case_moire(gallery: Gallery):
    size = 240
    cmyk = np.zeros((size, size, 4))
    cmyk[..., 0], cmyk[..., 1] = 0.45, 0.45
    good = halftone.screen_cmyk(cmyk, dpi=600, lpi=100)
    bad = halftone.screen_cmyk(cmyk, dpi=600, lpi=100, angles=(15.0, 22.5, 0.0, 45.0))
    fm = halftone.screen_cmyk_fm(cmyk, "blue-noise")
    sheet = contact_sheet([overprint(good), overprint(bad), overprint(fm)],
                          ["AM, C 15, M 75 degrees", "AM, C 15, M 22.5 degrees", "FM blue noise"], columns=3)
    return gallery.save("fail-moire", sheet), (
        "A flat tone of 45 % cyan and 45 % magenta: AM screens 60 degrees apart (the default) overlap "
        "in a fine, even rosette, while screens only 7.5 degrees apart beat against each other into "
        "a coarse moire pattern; FM screens have no angle and no moire.")


def section_failures(page: Page, gallery: Gallery) -> None:
    page.heading("Known failure cases", 1)
    page.paragraph("Where each method goes wrong and how that looks, beside the setting that avoids it. "
                   "The renders of one case share one exposure.")
    for anchor, title, make in _FAILURE_MAKERS:
        with step(f"failure case {anchor!r}"):
            path, explanation = make(gallery)
        page.label(f"gallery-{anchor}")
        page.heading(title, 2)
        page.figure(path, title, explanation)


# ----------------------------------------------------------------------------- running it


_STEP = ["starting"]


@contextlib.contextmanager
def step(name: str):
    """Name the step that runs inside, for the one-line message if it fails (a step that raises
    keeps its name, so the message names the innermost step that failed)."""
    previous = _STEP[0]
    _STEP[0] = name
    yield
    _STEP[0] = previous


def make_gallery(outdir: Path) -> dict:
    """Write the pictures and ``gallery.rst`` into ``outdir``; a summary (files, bytes, seconds)."""
    start = time.perf_counter()
    with step("creating the output folder"):
        gallery = Gallery(outdir)
    page = Page()
    page.heading("Gallery", 0)
    page.paragraph("Every picture on this page is computed by printkit when the documentation is built, by "
                   "``docs/make_gallery.py``: the photographs are scikit-image's bundled ``camera`` and "
                   "``astronaut``, the scenes are the bundled Cornell box and small scenes built through "
                   "``render3d``'s classes.")
    section_halftoning(page, gallery)
    section_colour(page, gallery)
    section_rendering(page, gallery)
    section_failures(page, gallery)
    with step("checking the output's size"):
        total = gallery.total_bytes()
        if total > MAX_TOTAL_BYTES:
            raise GalleryError(f"the pictures take {total} bytes, over the limit of {MAX_TOTAL_BYTES}")
    with step("writing gallery.rst"):
        rst = outdir / "gallery.rst"
        partial = outdir / "gallery.rst.partial"
        partial.write_text(page.text(), encoding="utf-8")
        os.replace(partial, rst)
    return {"files": len(gallery.written), "bytes": total, "seconds": time.perf_counter() - start}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Make the documentation gallery's pictures and page.")
    parser.add_argument("outdir", type=Path, help="folder for gallery.rst and gallery/*.png (docs/_generated)")
    parser.add_argument("--traceback", action="store_true", help="show the whole traceback of a failure")
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        # a warning of the toolkit's (values clipped, a scene feature a method cannot show) means a
        # picture is not what its caption says
        warnings.simplefilter("error", colorproc.ClippingWarning)
        warnings.simplefilter("error", render3d.SceneWarning)
        try:
            summary = make_gallery(args.outdir)
        except Exception as exc:  # any failure: reported in one line, as the documentation build shows it
            if args.traceback:
                raise
            message = " ".join(str(exc).split())
            print(f"make_gallery: {_STEP[0]} failed: {type(exc).__name__}: {message}", file=sys.stderr)
            return 1
    print(f"make_gallery: wrote {summary['files']} pictures ({summary['bytes'] / 1e6:.2f} MB) and "
          f"{args.outdir / 'gallery.rst'} in {summary['seconds']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
