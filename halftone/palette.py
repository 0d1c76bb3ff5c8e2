"""Dithering a colour image to a palette: error diffusion with any of the package's kernels, and
ordered dithering with any threshold map, to an arbitrary set of colours (an e-paper display's
inks, a retro machine's palette, a GIF's colour table).

The image (encoded sRGB in [0, 1]) and the palette are taken into a working space, where both the
nearest colour and the error are measured:

- ``space="linear"`` (default): linear-light RGB, where mixing dots of two colours gives their mean,
  so a region keeps the light it had (the choice of ``didder`` and of the print pipeline);
- ``space="lab"``: CIELAB (D65), where the nearest colour is the perceptually nearest (CIE 1976
  difference) and the error is spread in perceptual units.

**Error diffusion** (:data:`halftone.diffusion.DIFFUSION_KERNELS`, or a user kernel): each pixel,
with the error its neighbours passed on, takes the nearest palette colour, and its error (in all
three channels) goes to its unvisited neighbours by the kernel's weights, rows alternating
direction when ``serpentine`` (off by default, as for grey error diffusion). A pixel's value is clamped to the working space's box (what a
palette can show lies inside it) so that a colour far outside the palette's hull cannot pile up
error without bound.

**Ordered dithering** (:func:`halftone.matrices.threshold_map` names): each pixel is moved along
the space's grey axis (black to white) by 1/2 less its threshold (in [0, 1]) times the palette's
``spread`` before the nearest colour is taken (Bayer's rule with the palette's spacing in place of
the step between two grey levels); the default spread is the median distance from each palette
colour to its nearest other one, which makes a black-and-white palette exactly the bi-level
ordered dither in that space (lit where the value exceeds the threshold, as
:func:`halftone.ordered_dither` lights it; tested).

**The nearest colour** is found through a grid over the working space's box: each of its
``16 x 16 x 16`` cells lists the palette colours that can be nearest to some point in it (those whose
distance to the cell is at most the smallest distance within which some colour reaches all of the
cell), so a pixel compares a handful of colours whatever the palette's size, with the exact answer
(tested against comparing every colour). Ties go to the lower index.
"""

from __future__ import annotations

import numpy as np

from colorproc.jit import njit

__all__ = ["PALETTE_SPACES", "GRID_CELLS", "PaletteLookup", "dither_to_palette", "check_palette", "read_palette"]

#: The working spaces (see the module's notes).
PALETTE_SPACES = ("linear", "lab")
#: Cells of the nearest-colour grid per axis.
GRID_CELLS = 16
#: The working spaces' boxes: every encoded sRGB colour lies inside (CIELAB of sRGB's gamut, D65).
_BOXES = {"linear": (np.zeros(3), np.ones(3)),
          "lab": (np.array([0.0, -87.0, -108.0]), np.array([100.0, 99.0, 95.0]))}
#: The unit vector from black towards white in each working space, along which ordered dithering
#: moves a pixel.
_GREY_AXES = {"linear": np.full(3, 1.0 / np.sqrt(3.0)), "lab": np.array([1.0, 0.0, 0.0])}
#: The largest palette taken (indices are uint16).
MAX_COLOURS = 65535


def check_palette(palette) -> np.ndarray:
    """``palette`` as a ``(P, 3)`` float64 array of encoded sRGB in [0, 1]: float values as given,
    8-bit integers divided by 255 (so ``[[0, 0, 0], [255, 255, 255]]`` works); a ``ValueError`` naming
    the problem otherwise (not 2-D with 3 columns, fewer than 2 or more than :data:`MAX_COLOURS`
    colours, values outside [0, 1] or not finite)."""
    arr = np.asarray(palette)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"palette: expected (colours, 3) sRGB values, got shape {arr.shape}")
    if not 2 <= arr.shape[0] <= MAX_COLOURS:
        raise ValueError(f"palette: expected 2 to {MAX_COLOURS} colours, got {arr.shape[0]}")
    if arr.dtype.kind in "iu":
        if arr.min() < 0 or arr.max() > 255:
            raise ValueError("palette: integer colours must be 8-bit (0 to 255)")
        return arr.astype(np.float64) / 255.0
    if arr.dtype.kind != "f":
        raise ValueError(f"palette: expected numbers, got {arr.dtype}")
    out = arr.astype(np.float64)
    if not (np.all(np.isfinite(out)) and out.min() >= 0.0 and out.max() <= 1.0):
        raise ValueError("palette: colours must be finite sRGB values in [0, 1] (or 8-bit integers)")
    return out


def _to_space(rgb, space: str) -> np.ndarray:
    """Encoded sRGB ``(..., 3)`` in the working ``space`` (float64)."""
    import colorproc

    arr = np.asarray(rgb, np.float64)
    if space == "linear":
        return np.asarray(colorproc.srgb_to_linear(arr), np.float64)
    return np.asarray(colorproc.rgb_to_lab(arr), np.float64)


class PaletteLookup:
    """The nearest colour of a palette in a working space, through a grid (see the module's notes).

    ``colours``: ``(P, 3)`` float64 in the working space; ``lo``, ``hi``: the grid's box. Attributes
    for the kernels: ``starts`` ``(G**3 + 1,)`` and ``candidates`` (int32), the colours each cell lists;
    :meth:`nearest` answers from Python (for tests and small jobs)."""

    def __init__(self, colours, lo, hi, cells: int = GRID_CELLS):
        self.colours = np.ascontiguousarray(colours, np.float64)
        self.lo, self.hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        G = self.cells = int(cells)
        self.inv = G / (self.hi - self.lo)
        edges = [np.linspace(self.lo[k], self.hi[k], G + 1) for k in range(3)]
        # per axis and cell: the distance from each colour to the cell's slab, and to its far side
        near, far = [], []
        for k in range(3):
            c = self.colours[:, k][None, :]
            a, b = edges[k][:-1, None], edges[k][1:, None]
            near.append(np.maximum(0.0, np.maximum(a - c, c - b)) ** 2)  # (G, P)
            far.append(np.maximum(np.abs(c - a), np.abs(c - b)) ** 2)
        starts, cand = [0], []
        for i in range(G):
            for j in range(G):
                dmin = near[0][i][None, :] + near[1][j][None, :] + near[2]  # (G, P) over the third axis
                dmax = far[0][i][None, :] + far[1][j][None, :] + far[2]
                bound = dmax.min(axis=1, keepdims=True)
                for k in range(G):
                    hit = np.flatnonzero(dmin[k] <= bound[k])
                    cand.append(hit)
                    starts.append(starts[-1] + hit.size)
        self.starts = np.asarray(starts, np.int32)
        self.candidates = np.concatenate(cand).astype(np.int32)

    def nearest(self, points) -> np.ndarray:
        """The index of the nearest colour to each of ``points`` ``(..., 3)`` (clamped to the box first),
        by the compiled lookup."""
        pts = np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 3))
        out = np.empty(pts.shape[0], np.int32)
        _nearest_many(pts, self.colours, self.lo, self.hi, self.inv, self.cells, self.starts, self.candidates, out)
        return out.reshape(np.shape(points)[:-1])


@njit(cache=True, nogil=True)
def _nearest(v0, v1, v2, colours, lo, inv, G, starts, candidates):  # pragma: no cover - compiled
    """The index of the colour nearest to ``(v0, v1, v2)`` (inside the grid's box) among its cell's
    candidates; the lower index on a tie."""
    i = min(G - 1, max(0, int((v0 - lo[0]) * inv[0])))
    j = min(G - 1, max(0, int((v1 - lo[1]) * inv[1])))
    k = min(G - 1, max(0, int((v2 - lo[2]) * inv[2])))
    cell = (i * G + j) * G + k
    best, bd = -1, np.inf
    for q in range(starts[cell], starts[cell + 1]):
        p = candidates[q]
        d0 = v0 - colours[p, 0]
        d1 = v1 - colours[p, 1]
        d2 = v2 - colours[p, 2]
        d = d0 * d0 + d1 * d1 + d2 * d2
        if d < bd:
            best, bd = p, d
    return best


@njit(cache=True, nogil=True)
def _nearest_many(points, colours, lo, hi, inv, G, starts, candidates, out):  # pragma: no cover - compiled
    for n in range(points.shape[0]):
        v0 = min(max(points[n, 0], lo[0]), hi[0])
        v1 = min(max(points[n, 1], lo[1]), hi[1])
        v2 = min(max(points[n, 2], lo[2]), hi[2])
        out[n] = _nearest(v0, v1, v2, colours, lo, inv, G, starts, candidates)


@njit(cache=True, nogil=True)
def _palette_diffuse(work, colours, lo, hi, inv, G, starts, candidates, dy, dx, wts, serpentine,
                     out):  # pragma: no cover - compiled
    """Error diffusion of ``work`` ((H, W, 3) float64 in the working space) to the palette
    ``colours`` ((P, 3)); ``dy``, ``dx``, ``wts``: the kernel's taps (rows below and columns right of
    the pixel, mirrored on right-to-left rows); ``out`` (H, W) uint16 gets the indices. The error
    is held in ``max(dy) + 1`` rows of the image's width padded by the kernel's reach."""
    H, W = work.shape[0], work.shape[1]
    R = 0
    pad = 0
    for t in range(dy.shape[0]):
        R = max(R, dy[t])
        pad = max(pad, abs(dx[t]))
    err = np.zeros((R + 1, W + 2 * pad, 3))
    for y in range(H):
        rev = serpentine and (y & 1) == 1
        d = -1 if rev else 1
        x = W - 1 if rev else 0
        for _ in range(W):
            e0 = err[0, x + pad, 0]
            e1 = err[0, x + pad, 1]
            e2 = err[0, x + pad, 2]
            v0 = min(max(work[y, x, 0] + e0, lo[0]), hi[0])
            v1 = min(max(work[y, x, 1] + e1, lo[1]), hi[1])
            v2 = min(max(work[y, x, 2] + e2, lo[2]), hi[2])
            p = _nearest(v0, v1, v2, colours, lo, inv, G, starts, candidates)
            out[y, x] = p
            q0 = v0 - colours[p, 0]
            q1 = v1 - colours[p, 1]
            q2 = v2 - colours[p, 2]
            for t in range(dy.shape[0]):
                c = x + d * dx[t] + pad
                w = wts[t]
                err[dy[t], c, 0] += q0 * w
                err[dy[t], c, 1] += q1 * w
                err[dy[t], c, 2] += q2 * w
            x += d
        for r in range(R):  # the next row's error moves up; the last row starts empty
            for c in range(W + 2 * pad):
                err[r, c, 0] = err[r + 1, c, 0]
                err[r, c, 1] = err[r + 1, c, 1]
                err[r, c, 2] = err[r + 1, c, 2]
        for c in range(W + 2 * pad):
            err[R, c, 0] = 0.0
            err[R, c, 1] = 0.0
            err[R, c, 2] = 0.0


@njit(cache=True, nogil=True)
def _palette_ordered(work, colours, lo, hi, inv, G, starts, candidates, thresholds, offset, out,
                     r0, r1):  # pragma: no cover - compiled
    """Ordered dithering of rows ``r0 .. r1 - 1`` of ``work`` to the palette: each pixel moved by
    ``(1/2 - threshold) offset`` (``offset`` (3,): the spread along the space's grey axis;
    ``thresholds`` (h, w) tiled from the image's origin), then its nearest colour."""
    th, tw = thresholds.shape[0], thresholds.shape[1]
    for y in range(r0, r1):
        for x in range(work.shape[1]):
            o = 0.5 - thresholds[y % th, x % tw]
            v0 = min(max(work[y, x, 0] + o * offset[0], lo[0]), hi[0])
            v1 = min(max(work[y, x, 1] + o * offset[1], lo[1]), hi[1])
            v2 = min(max(work[y, x, 2] + o * offset[2], lo[2]), hi[2])
            out[y, x] = _nearest(v0, v1, v2, colours, lo, inv, G, starts, candidates)


#: Colours of a palette its spread is measured on (a sample of larger palettes).
SPREAD_SAMPLE = 1024


def _spread(colours: np.ndarray) -> float:
    """The median distance from each colour to its nearest other colour (working space; on a
    sample of :data:`SPREAD_SAMPLE` colours of a larger palette)."""
    if len(colours) > SPREAD_SAMPLE:
        colours = colours[np.random.default_rng(0).choice(len(colours), SPREAD_SAMPLE, replace=False)]
    d = np.sqrt(((colours[:, None, :] - colours[None, :, :]) ** 2).sum(axis=-1))
    np.fill_diagonal(d, np.inf)
    return float(np.median(d.min(axis=1)))


def dither_to_palette(image, palette, method: str = "floyd-steinberg", *, space: str = "linear",
                      serpentine: bool = False, spread: float | None = None, kernel=None) -> np.ndarray:
    """The index into ``palette`` of each pixel of ``image`` dithered to it (see the module's notes).

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
        Encoded sRGB in [0, 1] (values outside are clipped; NaN is refused).
    palette : array_like, shape (P, 3)
        The colours, encoded sRGB in [0, 1] or 8-bit integers (:func:`check_palette`).
    method : str
        An error-diffusion kernel of :data:`halftone.diffusion.DIFFUSION_KERNELS` (or an alias, or
        ``kernel=`` for one of the user's), or a threshold map name for ordered dithering.
    space : {"linear", "lab"}
        Where colours are compared and errors measured.
    serpentine : bool
        Error diffusion: alternate the rows' direction (off by default, as
        :func:`halftone.error_diffusion` runs the fixed kernels).
    spread : float, optional
        Ordered dithering: how far the thresholds 0 to 1 move a pixel along the grey axis, in the
        working space's units (default the palette's median nearest-neighbour distance).
    kernel : array_like, optional
        A user error-diffusion kernel, as :func:`halftone.error_diffusion` takes it.

    Returns
    -------
    numpy.ndarray, shape (H, W), uint16
        Palette indices; ``palette[indices]`` is the dithered image.
    """
    from colorproc.checks import check_choice

    from .diffusion import _user_kernel, diffusion_kernel, variable_method
    from .matrices import is_threshold_map_name
    from .ordered import _as_thresholds

    space = check_choice(space, PALETTE_SPACES, "space")
    pal = check_palette(palette)
    rgb = _check_image(image)
    np.clip(rgb, 0.0, 1.0, out=rgb)
    lo, hi = _BOXES[space]
    colours = _to_space(pal, space)
    lookup = PaletteLookup(colours, lo, hi)
    work = np.ascontiguousarray(_to_space(rgb, space))
    out = np.empty(rgb.shape[:2], np.uint16)
    key = str(method).strip().lower()
    args = (work, lookup.colours, lookup.lo, lookup.hi, lookup.inv, lookup.cells, lookup.starts, lookup.candidates)
    if kernel is not None:
        kern, fractions = _user_kernel(kernel)
    else:
        try:
            kern = diffusion_kernel(key)
        except ValueError:
            kern = None
        fractions = None if kern is None else kern.fractions
    if kern is not None:
        dy, dx = kern.as_arrays()
        _palette_diffuse(*args, dy, dx, np.ascontiguousarray(fractions, np.float64), bool(serpentine), out)
        return out
    if variable_method(key) is not None:
        raise ValueError(f"method: {method!r} chooses its weights by the grey level; to a palette, use a fixed "
                         "kernel (floyd-steinberg, jarvis-judice-ninke, stucki, ...) or a threshold map")
    if not is_threshold_map_name(key):
        from .diffusion import DIFFUSION_KERNELS
        from .matrices import THRESHOLD_MAPS

        raise ValueError(f"method: unknown method {method!r} for a palette (an error-diffusion kernel: "
                         f"{', '.join(DIFFUSION_KERNELS)}; or a threshold map: {', '.join(THRESHOLD_MAPS)}, "
                         "bayer<N>, clustered<N>)")
    t = np.ascontiguousarray(_as_thresholds(key), np.float64)
    if spread is None:
        s = _spread(colours)
    else:
        try:
            s = float(spread)
        except (TypeError, ValueError):
            s = float("nan")
        if not np.isfinite(s) or s < 0:
            raise ValueError(f"spread: expected a non-negative number, got {spread!r}")
    from colorproc.parallel import run_over

    offset = s * _GREY_AXES[space]
    run_over(out.shape[0], lambda a, b: _palette_ordered(*args, t, offset, out, a, b),
             smallest=max(1, 65536 // out.shape[1]))
    return out


#: Integer images taken, and the code of white in each.
_INTEGER_WHITE = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}


def _check_image(image) -> np.ndarray:
    """``image`` as ``(H, W, 3)`` float64 encoded sRGB: floats as given, uint8 and uint16 codes
    scaled from their full range; a ``ValueError`` naming ``image`` and the problem otherwise."""
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"image: expected an (H, W, 3) sRGB image to dither to a palette, got shape {arr.shape}")
    if arr.dtype in _INTEGER_WHITE:
        return arr.astype(np.float64) / _INTEGER_WHITE[arr.dtype]
    if arr.dtype.kind != "f":
        raise ValueError(f"image: expected uint8, uint16 or float sRGB values, got {arr.dtype}")
    rgb = arr.astype(np.float64)
    if np.isnan(rgb).any():
        raise ValueError("image: NaN values cannot be dithered to a palette")
    return rgb


def read_palette(spec: str) -> np.ndarray:
    """A palette from the command line: an image file whose distinct colours are the palette (in the
    order they first appear, row by row, as ImageMagick's ``-remap`` takes a palette image), or
    colours written as hexadecimal sRGB separated by commas (``"#000000,#ffffff,c81e1e"``). Returns
    ``(P, 3)`` uint8; a ``ValueError`` naming ``--palette`` and the problem otherwise."""
    import os
    import re

    text = str(spec).strip()
    if not os.path.exists(text) and re.fullmatch(r"#?[0-9a-fA-F]{6}(\s*,\s*#?[0-9a-fA-F]{6})*", text):
        colours = [c.strip().lstrip("#") for c in text.split(",")]
        pal = np.array([[int(c[i:i + 2], 16) for i in (0, 2, 4)] for c in colours], np.uint8)
    else:
        if not os.path.exists(text):
            raise ValueError(f"--palette {text}: no such file, and not colours written as hexadecimal sRGB "
                             "(#rrggbb, separated by commas)")
        from colorproc import read_image
        from colorproc.io import encoded_srgb

        data = read_image(text, alpha="composite")
        if data.encoding == "coverage":
            raise ValueError(f"--palette {text}: a CMYK image; give an RGB or grey image of the palette's colours")
        px = np.asarray(encoded_srgb(data), np.float64)
        if px.ndim == 2:
            px = np.repeat(px[..., None], 3, axis=2)
        codes = np.rint(np.clip(px[..., :3], 0.0, 1.0) * 255.0).astype(np.uint8).reshape(-1, 3)
        _, first = np.unique(codes, axis=0, return_index=True)
        pal = codes[np.sort(first)]
    try:
        check_palette(pal)
    except ValueError as exc:
        raise ValueError(f"--palette {text}: {exc}") from None
    return pal
