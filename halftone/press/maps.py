"""Pictures of what is wrong with a print, beside its preview: where the eye sees the print differ
(S-CIELAB), where the ink is at its limit, where colours are out of the printer's gamut, and small
pictures of the original and the plates for the report page (:mod:`halftone.press.report_page`).

Every picture is on the comparison's grid: one pixel per ``k x k`` block of the page (``k = 1`` for a
page of up to :data:`halftone.press.pipeline.COMPARE_PIXELS` pixels), so a poster's pictures are as
small as a postcard's. The original, the plates and the total ink are block means
(:class:`BlockMeans`, taken band by band); the differences are those of the block's sampled pixel
(the comparison's jittered subsample), the S-CIELAB map on the viewing stage's own grid.

``map-scielab.png``
    The S-CIELAB difference (:data:`SCIELAB_STOPS`: black where it is invisible, through purple
    and orange, to pale yellow at 12 and more).
``map-ink.png``
    Total ink (C + M + Y + K): white for none, black for 400 %; red where any pixel of the block
    prints at the ink limit.
``map-gamut.png``
    The original in grey at half contrast, green where the separation alone (no screen) is more
    than :data:`halftone.press.report.GAMUT_DE` from the original: the colours this printer cannot
    make.
``thumb-original.png``, ``thumb-plates.png``
    The original, and the four plates' coverage side by side in their inks' colours (C, M, Y, K).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["BlockMeans", "MAP_FILES", "SCIELAB_STOPS", "block_grid", "scielab_colours", "write_maps"]

#: The pictures :func:`write_maps` writes.
MAP_FILES = ("map-scielab.png", "map-ink.png", "map-gamut.png", "thumb-original.png", "thumb-plates.png")

#: The S-CIELAB map's colour scale: (difference, encoded sRGB), linear between the stops. Below 1 the
#: difference is invisible; 1 to 3 is seen side by side; above 6 at a glance.
SCIELAB_STOPS = ((0.0, (0.0, 0.0, 0.0)), (1.0, (0.22, 0.08, 0.45)), (3.0, (0.72, 0.2, 0.5)),
                 (6.0, (1.0, 0.5, 0.12)), (12.0, (1.0, 0.95, 0.6)))

#: The inks' colours in the plate thumbnails (encoded sRGB of a solid).
INK_COLOURS = ((0.0, 0.62, 0.88), (0.9, 0.0, 0.49), (1.0, 0.93, 0.0), (0.1, 0.1, 0.1))

_LIMIT_RED = (0.9, 0.05, 0.05)
_GAMUT_GREEN = (0.1, 0.95, 0.3)


def block_grid(height: int, width: int, k: int) -> tuple[int, int]:
    """The grid of ``k x k`` blocks of a ``height x width`` page, as the comparison's subsample lays
    it: whole blocks only (the rows and columns short of a block at the bottom and right are left out)."""
    return max(1, int(height) // int(k)), max(1, int(width) // int(k))


class BlockMeans:
    """Means of ``channels`` over the ``k x k`` blocks of a page (:func:`block_grid`), band by band:
    :meth:`add` takes the page's next rows (``(n, width, channels)``) in order, rows short of a block
    held for the next; :attr:`means` ``(rows, cols, channels)`` float32 is complete once every row
    came."""

    def __init__(self, height: int, width: int, k: int, channels: int):
        self.height, self.width, self.k, self.channels = int(height), int(width), int(k), int(channels)
        self.rows, self.cols = block_grid(height, width, k)
        self.means = np.zeros((self.rows, self.cols, self.channels), np.float32)
        self._pending = None
        self._done = 0  # block rows done
        self._received = 0

    def add(self, rows) -> None:
        from colorproc.areas import area_mean

        arr = np.asarray(rows, np.float32)
        self._received += arr.shape[0]
        if self._pending is not None:
            arr = np.concatenate([self._pending, arr])
        k = self.k
        whole = min(arr.shape[0] // k, self.rows - self._done)
        self._pending = arr[whole * k:] if whole * k < arr.shape[0] else None
        if self._done >= self.rows or whole == 0:
            if self._received >= self.height:
                self._pending = None
            return
        take = arr[:whole * k, :self.cols * k]
        self.means[self._done:self._done + whole] = area_mean(take, whole, self.cols) if k > 1 else take
        self._done += whole
        if self._received >= self.height:
            self._pending = None


def _ramp(values: np.ndarray, stops) -> np.ndarray:
    xs = np.array([s for s, _ in stops])
    cols = np.array([c for _, c in stops])
    v = np.clip(np.asarray(values, np.float64), xs[0], xs[-1])
    return np.stack([np.interp(v, xs, cols[:, i]) for i in range(3)], axis=-1).astype(np.float32)


def scielab_colours(de) -> np.ndarray:
    """Encoded sRGB of the S-CIELAB map for differences ``de`` (:data:`SCIELAB_STOPS`)."""
    return _ramp(np.nan_to_num(np.asarray(de, np.float64), nan=SCIELAB_STOPS[-1][0]), SCIELAB_STOPS)


def _grey(rgb: np.ndarray) -> np.ndarray:
    import colorproc

    y = colorproc.rgb_to_xyz(np.asarray(rgb, np.float32))[..., 1]
    return np.asarray(colorproc.linear_to_srgb(np.clip(y, 0.0, 1.0)), np.float32)


def map_images(blocks: np.ndarray, scielab_de, contone_de, ink_limit, gamut_de: float) -> dict:
    """The pictures (encoded sRGB float32 arrays by file name) from the block means ``blocks``
    ``(rows, cols, 8)``: original sRGB (3), separation C, M, Y, K (4) and the share of pixels at
    the ink limit (1); ``scielab_de`` on its grid; ``contone_de`` (the separation alone at each
    block's sampled pixel, the blocks' grid) or None; ``ink_limit`` (a fraction of 4) or None."""
    original, cmyk, at_limit = blocks[..., :3], blocks[..., 3:7], blocks[..., 7]
    total = cmyk.sum(axis=-1)
    ink = np.repeat((1.0 - np.clip(total / 4.0, 0.0, 1.0))[..., None], 3, axis=-1).astype(np.float32)
    if ink_limit is not None:
        ink[at_limit > 0] = _LIMIT_RED
    grey = 0.25 + 0.5 * _grey(original)
    gamut = np.repeat(grey[..., None], 3, axis=-1)
    if contone_de is not None:
        de = np.asarray(contone_de).reshape(gamut.shape[:2])
        gamut[de > gamut_de] = _GAMUT_GREEN
    plates = []
    for i, colour in enumerate(INK_COLOURS):
        c = np.clip(cmyk[..., i:i + 1], 0.0, 1.0)
        plates.append(1.0 - c * (1.0 - np.array(colour, np.float32)))
        if i < 3:
            plates.append(np.ones((cmyk.shape[0], max(1, cmyk.shape[1] // 40), 3), np.float32))
    return {"map-scielab.png": scielab_colours(scielab_de), "map-ink.png": ink, "map-gamut.png": gamut,
            "thumb-original.png": np.clip(original, 0.0, 1.0).astype(np.float32),
            "thumb-plates.png": np.concatenate(plates, axis=1).astype(np.float32)}


def write_maps(folder, images: dict, icc_profile: bytes | None = None) -> list[str]:
    """Write :func:`map_images`' pictures into ``folder`` (8-bit sRGB PNG); returns their names."""
    from colorproc.io import write_image

    names = []
    for name, img in images.items():
        write_image(Path(folder) / name, img, bit_depth=8, icc_profile=icc_profile)
        names.append(name)
    return names
