"""The print as a person sees it at a viewing distance: the job's headline colour error (S-CIELAB)
and its preview, band by band.

At a normal viewing distance the eye does not resolve a halftone screen: what it sees is the print
through its own spatial filter, sharp in luminance and much blurrier in colour. The stage takes the
screening pass's fine simulation (the Yule-Nielsen mean XYZ^(1/n) of blocks of about half a preview
pixel, filtered along the rows as the screening kernels make it:
:attr:`halftone.press.screening.PageScreener.fine`) and makes of it, band by band:

- the print at the preview's resolution, sampled without aliasing: the blocks are filtered with a
  quadratic B-spline before each pixel is taken (in the Yule-Nielsen domain, so that a flat tint
  keeps the colour the printer model gives it), then raised to the power n. A box per preview pixel
  (what the report's per-pixel figure compares) folds a screen finer than half the preview's
  resolution into a moire the paper does not show: 100 lpi at 150 ppi printed a visible 50-lpi beat.
- the headline colour error, S-CIELAB (Zhang and Wandell 1996, 1997;
  :class:`colorproc.difference.SCIELABBands`): the image as separated and that print, both filtered
  as the eye sees them at ``viewing_distance_mm`` (default 300 mm, a print held in the hand),
  compared by CIEDE2000 on a jittered subsample of pixels. For the relative intent the print is taken
  media-relative (the paper as white, as an eye adapted to the paper sees it), as the separation's own
  error is; for the absolute intent, as it is. Where the preview is much finer than the eye (more
  than twice :data:`ANALYSIS_SAMPLES_PER_DEGREE`), both images are box-averaged by a power of two
  first, which keeps the cost that of a 150-ppi page. A preview with fewer than
  :func:`resolved_ppi` pixels per inch (137 at 300 mm: the eye's narrowest filter term a pixel wide)
  is coarser than the eye; the report warns that the figure then takes in the screen's aliasing.
- ``preview.png``: that print through the eye's resolution at the distance
  (:class:`colorproc.difference.EyeResolutionBands`, in linear light), so a flat tint looks flat, as on
  paper; ``loupe.png`` keeps the dots.

Measured on a flat in-gamut tint at 1200 dpi, 150 ppi, 300 mm (tests/halftone/press/test_viewing.py):
S-CIELAB 0.71 at 150 lpi and 0.96 at 100 lpi, 20 at 25 lpi, against 8 to 29 pixel by pixel.
"""

from __future__ import annotations

import math

import numpy as np

import colorproc
from colorproc.areas import block_mean, whole_blocks
from colorproc.cie import LINEAR_RGB_FROM_XYZ
from colorproc.difference import SCIELAB_FILTERS, EyeResolutionBands, HeldRows, SCIELABBands, samples_per_degree

from .screening import anti_alias_kernel
from .separation import media_relative_xyz

__all__ = ["ANALYSIS_SAMPLES_PER_DEGREE", "PrintViewing", "along_rows", "analysis_step", "memory_bytes", "resolved_ppi",
           "viewing_warnings"]

#: The S-CIELAB comparison works at no fewer samples per degree than this: a sample is about one
#: standard deviation of the eye's narrowest filter term (0.05 degrees of spread, 0.035 of deviation).
ANALYSIS_SAMPLES_PER_DEGREE = 30.0


def analysis_step(ppi: float, viewing_distance_mm: float) -> int:
    """The power of two by which the comparison box-averages a preview at ``ppi`` seen from
    ``viewing_distance_mm``: the largest keeping :data:`ANALYSIS_SAMPLES_PER_DEGREE` (at most 64,
    a band's rows)."""
    spd = samples_per_degree(ppi, viewing_distance_mm)
    q = 1
    while q < 64 and spd / (2 * q) >= ANALYSIS_SAMPLES_PER_DEGREE:
        q *= 2
    return q


def resolved_ppi(viewing_distance_mm: float) -> float:
    """The preview resolution (pixels per inch) at which the eye's narrowest filter term spans one
    pixel at ``viewing_distance_mm``: below it a preview pixel is coarser than the eye resolves."""
    spread = SCIELAB_FILTERS["luminance"][0][1]  # degrees; the standard deviation is spread / sqrt 2
    per_degree = math.sqrt(2.0) / spread
    return per_degree / samples_per_degree(1.0, viewing_distance_mm)


def along_rows(fine, s: int) -> np.ndarray:
    """The anti-aliasing filter along the rows of a fine simulation held whole (``(H s, W s, 3)``
    XYZ^(1/n), :func:`halftone.press.printer.yule_nielsen_means`), taken once per pixel: ``(H s, W,
    3)`` float32, what the screening kernels give band by band
    (:attr:`halftone.press.screening.PageScreener.fine`; the same to float32 rounding)."""
    import cv2

    s = int(s)
    arr = np.ascontiguousarray(fine, np.float32)
    if s == 1:
        return arr
    k = anti_alias_kernel(s).astype(np.float32)
    out = cv2.sepFilter2D(arr, cv2.CV_32F, k, np.ones(1, np.float32), borderType=cv2.BORDER_REFLECT)
    return np.ascontiguousarray(out[:, s // 2::s])


class _AntiAlias:
    """The fine simulation, filtered along its rows (``s`` rows of XYZ^(1/n) a preview row,
    :attr:`halftone.press.screening.PageScreener.fine`), to XYZ at the preview's resolution, over
    bands: each preview row the same filter down the columns (:func:`halftone.press.screening.
    anti_alias_kernel`, three boxes of ``s`` blocks: a quadratic B-spline; for ``s = 2`` the weights
    1, 3, 3, 1 over 4 rows), the page's top and bottom mirrored, raised to the Yule-Nielsen ``n``.
    The B-spline's response is zero at every multiple of the preview's sampling rate, where a
    screen's frequencies fold into moire near zero, and below 0.2 % within a tenth of it; the
    preview pixel's own box, the simulation the report compares pixel by pixel, lets through the
    sinc of the distance there (up to 20 %)."""

    def __init__(self, width: int, height: int, s: int, yn_n: float):
        self.s, self.n = int(s), np.float32(yn_n)
        self.width, self.rows = int(width), int(height) * self.s
        self.kernel = anti_alias_kernel(self.s).astype(np.float32)
        L = len(self.kernel)
        self._off = self.s // 2 - L // 2  # preview row i takes fine rows s i + off .. s i + off + L - 1
        margin = max(0, -self._off, self._off + L - self.s)
        self._held = HeldRows(self.rows, margin, self.s, align=self.s)

    def push(self, fine):
        """The next fine rows; returns ``(row, xyz)``: the preview-resolution XYZ from preview row
        ``row`` on that is complete (possibly none)."""
        ready = self._held.add(np.asarray(fine, np.float32))
        if ready is None:
            return self._held.done // self.s, np.empty((0, self.width, 3), np.float32)
        y0, block, inner = ready
        s, b0 = self.s, y0 - inner.start
        n = (inner.stop - inner.start) // s
        out = np.zeros((n, self.width, 3), np.float32)
        first = y0 + self._off  # fine row of the first preview row's first tap
        for k, w in enumerate(self.kernel):
            lo = first + k - b0
            if first + k >= 0 and first + k + s * (n - 1) < self.rows:
                taps = block[lo:lo + s * (n - 1) + 1:s]
            else:  # the page's first or last rows: mirrored as OpenCV's BORDER_REFLECT
                r = first + k + s * np.arange(n)
                r = np.where(r < 0, -r - 1, np.where(r >= self.rows, 2 * self.rows - r - 1, r))
                taps = block[r - b0]
            out += w * taps
        np.maximum(out, 0.0, out=out)
        return y0 // s, np.power(out, self.n, out=out)


class PrintViewing:
    """The print seen at ``opts.viewing_distance_mm``, over bands of rows of a ``height x width``
    page at ``opts.ppi``: :meth:`push` takes each band of the image as separated (encoded sRGB) and
    of the fine simulation (``blocks`` rows a pixel, XYZ^(1/n) of the print filtered along the rows,
    absolute: :attr:`halftone.press.screening.PageScreener.fine`) and returns the preview's rows that are
    complete; :meth:`errors` gives the S-CIELAB differences at the end (see the module's notes).

    ``subsample(shape) -> (index, k)`` picks the comparison's points on the analysis grid (the
    pipeline's jittered subsample)."""

    def __init__(self, height: int, width: int, opts, paper, subsample, blocks: int):
        self.height, self.width = int(height), int(width)
        self.distance = float(opts.viewing_distance_mm)
        self.ppi = float(opts.ppi)
        self.spd = samples_per_degree(self.ppi, self.distance)
        self.q = analysis_step(self.ppi, self.distance)
        self.relative = opts.separation_method in ("model", "icc") and opts.intent == "relative"
        self._paper = paper
        Ha, Wa = -(-self.height // self.q), -(-self.width // self.q)
        index, self.k = subsample((Ha, Wa))
        self.analysis_shape = (Ha, Wa)
        self._scielab = SCIELABBands(Wa, Ha, self.spd / self.q, points=None if self.k == 1 else index)
        self._eye = EyeResolutionBands(self.width, self.height, self.spd)
        self._aa = _AntiAlias(self.width, self.height, blocks, opts.yn_n)
        self._reference, self._ref0 = [], 0  # the separated rows not yet compared, from row _ref0
        self._pending = None  # rows short of a block of q, for the next push

    def push(self, separated_srgb, fine):
        """Add the next rows; returns ``(row, srgb)``: the preview's rows from ``row`` on that are
        now complete (encoded sRGB float32, possibly none)."""
        self._reference.append(np.asarray(separated_srgb, np.float32))
        row, xyz = self._aa.push(fine)
        if xyz.shape[0]:
            n = xyz.shape[0]
            held = np.concatenate(self._reference) if len(self._reference) > 1 else self._reference[0]
            ref, rest = held[row - self._ref0:row - self._ref0 + n], held[row - self._ref0 + n:]
            self._reference, self._ref0 = [rest], row + n
            seen_as = media_relative_xyz(xyz, self._paper) if self.relative else xyz
            self._analyse(colorproc.rgb_to_xyz(ref), np.asarray(seen_as, np.float32), row + n)
        row, xyz = self._eye.push(xyz)
        if not xyz.shape[0]:
            return row, xyz
        lin = np.clip(xyz @ LINEAR_RGB_FROM_XYZ.T.astype(np.float32), 0.0, 1.0)
        return row, np.asarray(colorproc.linear_to_srgb(lin), np.float32)

    def _analyse(self, reference, test, end: int) -> None:
        """Rows of both images to the comparison, box-averaged by ``q``: whole blocks of ``q`` rows,
        the rest held for the next rows (the page's last block as it is)."""
        if self.q > 1:
            last = end == self.height
            held = self._pending or (None, None)
            reference, ref_rest = whole_blocks(held[0], reference, self.q, last)
            test, test_rest = whole_blocks(held[1], test, self.q, last)
            self._pending = None if ref_rest is None else (ref_rest, test_rest)
            if not reference.shape[0]:
                return
        self._scielab.push(block_mean(reference, self.q), block_mean(test, self.q))

    def errors(self) -> np.ndarray:
        """The S-CIELAB difference at each point of the subsample (its grid's shape)."""
        return self._scielab.difference()

    def describe(self) -> dict:
        """The viewing conditions, for the report."""
        return {"viewing_distance_mm": self.distance, "samples_per_degree": round(self.spd, 3),
                "analysis_ppi": round(self.ppi / self.q, 3), "resolved_ppi": round(resolved_ppi(self.distance), 1),
                "print": "media-relative (the paper as white)" if self.relative else "absolute",
                "subsample_block": self.k}


def viewing_warnings(ppi: float, viewing_distance_mm: float) -> list[str]:
    """The warning a preview coarser than the eye resolves gives (:func:`resolved_ppi`)."""
    need = resolved_ppi(viewing_distance_mm)
    if ppi >= need:
        return []
    return [f"the preview's {ppi:g} ppi is coarser than the eye resolves at {viewing_distance_mm:g} mm "
            f"({math.ceil(need)} ppi or more): the S-CIELAB error takes in the screen's aliasing at that "
            "resolution and overstates what a viewer sees; give a higher --ppi"]


def memory_bytes(width: int, opts, blocks: int, band_rows: int) -> int:
    """The bytes :class:`PrintViewing` holds for a page ``width`` pixels wide with ``opts``
    (``blocks`` rows a pixel of the fine simulation, bands of ``band_rows``): two bands of the fine
    simulation in flight and the rows its anti-aliasing holds; the rows the S-CIELAB filter holds on
    the analysis grid (six channels, with a plane's copy while filtering) and the eye filter's at the
    preview's resolution; besides, per point of the subsample, 40 bytes (its filtered values and place)."""
    W, s, n = int(width), int(blocks), int(band_rows)
    spd = samples_per_degree(opts.ppi, opts.viewing_distance_mm)
    q = analysis_step(opts.ppi, opts.viewing_distance_mm)
    fine = 3 * (n + 2) * s * W * 12
    scielab = SCIELABBands(-(-W // q), 1, spd / q).held_bytes(-(-n // q))
    eye = EyeResolutionBands(W, 1, spd).held_bytes(n)
    return int(fine + scielab + eye)
