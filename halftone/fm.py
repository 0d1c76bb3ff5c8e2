"""Stochastic (FM) screening of CMYK plates: blue-noise masks or error diffusion.

Frequency-modulated screens print every tone with dots of one size (a device pixel) and vary how
many there are, so they have no screen angle, no rosette and no moire; their cost is a grainier
look on presses with large dot gain. Plates follow :mod:`halftone.screens`' conventions: input ink
coverage 0 (none) .. 1 (solid), output ``bool`` with ``True`` = paper, ``False`` = ink (the package's
one polarity); :class:`FMBands` gives the ink bits (``True`` = ink) for plate files with ``ink=True``.

``method="blue-noise"`` (default)
    A pixel at global position ``(Y, X)`` (``origin`` plus its index) is inked where
    ``coverage > T_k(Y mod n, X mod n)``, ``T`` the thresholds ``(rank + 1/2) / n^2`` of
    :func:`halftone.bluenoise.blue_noise_mask` (void-and-cluster, ``n = size``). The four plates
    use the same mask under four different symmetries and toroidal shifts (:data:`PLATE_TRANSFORMS`),
    so their dots are placed independently of each other: overprints follow Demichel's
    random-overlap statistics (C and M at 50 % each overlap on about 25 % of the page, not 50 %
    as the same mask would give: dot-on-dot). Each plate's ink count over a whole mask tile is
    exact to ``1 / (2 n^2)``. Pure function of the global position, so tiles give the bits of the
    whole plate.
``method="error-diffusion"`` (or a diffusion name of :func:`halftone.error_diffusion`)
    Any error-diffusion name is taken (e.g. ``"ostromoukhov"``, ``"floyd-steinberg"``). Each plate
    is diffused on its own (``error-diffusion`` means Ostromoukhov's variable
    coefficients with serpentine rows: blue noise without the artefacts of fixed kernels at
    light and dark tones). Error diffusion runs along rows over the whole plate, so it cannot
    be tiled across: ``origin`` must be ``(0, 0)``.

:class:`FMBands` screens a page given band by band from the top (blue noise, or the
variable-coefficient diffusions carrying each plate's error line from band to band), with the
bits of :func:`screen_cmyk_fm` on the whole page; the four plates of a band are diffused on
parallel threads.
"""

from __future__ import annotations

import numpy as np

from colorproc.checks import as_float_image

from .bluenoise import blue_noise_thresholds

__all__ = ["FM_METHODS", "PLATE_TRANSFORMS", "FMBands", "screen_cmyk_fm", "plate_thresholds"]

FM_METHODS = ("blue-noise", "error-diffusion")

#: Per plate (C, M, Y, K): (transpose, flip rows, flip columns, shift as a fraction of the mask
#: side (dy, dx)): four different views of one blue-noise mask.
PLATE_TRANSFORMS = (
    (False, False, False, (0.0, 0.0)),
    (True, False, False, (0.5, 0.25)),
    (False, True, False, (0.25, 0.625)),
    (True, False, True, (0.75, 0.375)),
)


def plate_thresholds(k: int, size: int = 64, seed: int = 0) -> np.ndarray:
    """The (size, size) float32 threshold tile of plate ``k`` (0 = C .. 3 = K)."""
    t = np.asarray(blue_noise_thresholds(size, 1.5, seed), dtype=np.float32)
    transpose, flip_y, flip_x, (fy, fx) = PLATE_TRANSFORMS[k]
    if transpose:
        t = t.T
    if flip_y:
        t = t[::-1]
    if flip_x:
        t = t[:, ::-1]
    t = np.roll(t, (int(round(fy * size)), int(round(fx * size))), axis=(0, 1))
    return np.ascontiguousarray(t)


def _blue_noise(arr, y0: int, x0: int, size: int, seed: int, out, ink: bool) -> None:
    """Blue-noise plates of the coverages ``arr`` (rows, W, 4) whose first pixel lies at page
    position ``(y0, x0)``, into ``out`` (rows, W, 4) bool: True = ink with ``ink``, else True = paper."""
    compare = np.greater if ink else np.less_equal
    H, W = arr.shape[:2]
    ys = (np.arange(H) + y0) % size
    x0 %= size
    reps = -(-(W + x0) // size)
    for k in range(4):  # the tile's rows, repeated across: 2.6 times as fast as indexing every pixel
        rows = np.tile(plate_thresholds(k, size, seed)[ys], (1, reps))[:, x0:x0 + W]
        compare(arr[:, :, k], rows, out=out[:, :, k])


def _store(white, out, ink: bool) -> None:
    """A plate diffused as light (True = white, paper) into ``out``: as it is, or its ink bits."""
    if ink:
        np.logical_not(white, out=out)
    else:
        np.copyto(out, white)


def _method_key(method) -> str:
    key = str(method).strip().lower().replace("_", "-")
    if key in ("blue-noise", "bluenoise", "blue"):
        return "blue-noise"
    return "ostromoukhov" if key in ("error-diffusion", "ed") else key


def _check_coverages(arr, who: str):
    from colorproc import ImageValueError

    if arr.ndim != 3 or arr.shape[2] != 4:
        raise ValueError(f"{who}: cmyk must be (H, W, 4) (C, M, Y, K), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ImageValueError(f"{who}: cmyk contains NaN or infinite values")
    if arr.size and (arr.min() < 0 or arr.max() > 1):
        raise ImageValueError(f"{who}: coverages must lie in [0, 1], got [{arr.min():g}, {arr.max():g}]")


class FMBands:
    # after an error inside a band (a stop, NaN) the plates' error lines may stand at different
    # rows: the object refuses further bands rather than give wrong bits
    """FM screening of a page's four plates given in bands of rows from the top.

    ``width``: the page's width in pixels; ``method``: ``"blue-noise"`` or a variable-coefficient
    diffusion (``"error-diffusion"`` = ``"ostromoukhov"``, ``"zhou-fang"``), as for
    :func:`screen_cmyk_fm`; ``size``, ``seed``: the blue-noise mask; ``threads``: threads the four
    plates of a band are diffused on (default :func:`colorproc.parallel.thread_count`).
    :meth:`push` screens the next band ((rows, width, 4) coverages in [0, 1], float32 or float64)
    and returns its (rows, width, 4) bool plates, True = paper (``ink=True``: True = ink, the bits
    plate files store): together the bits of
    :func:`screen_cmyk_fm` on the whole page (blue noise from the band's position; diffusion
    carrying each plate's error line, :class:`halftone.diffusion.VariableRows`). The fixed
    diffusion kernels run over whole plates only (:func:`screen_cmyk_fm`).
    """

    def __init__(self, width: int, method: str = "blue-noise", *, size: int = 64, seed: int = 0,
                 threads: int | None = None, ink: bool = False):
        from .diffusion import VariableRows, variable_method

        self.width = int(width)
        self.method = _method_key(method)
        self.size, self.seed = int(size), int(seed)
        self.threads = threads
        self.ink = bool(ink)
        self._rows = None
        if self.method != "blue-noise":
            if variable_method(self.method) is None:
                raise ValueError(f"FMBands: unknown method {method!r}; use blue-noise, error-diffusion "
                                 "(ostromoukhov) or zhou-fang (the fixed diffusion kernels run over whole "
                                 "plates: screen_cmyk_fm)")
            self._rows = [VariableRows(self.width, self.method, seed=self.seed) for _ in range(4)]
        self.rows_done = 0
        self._spent = False

    def push(self, cmyk, check: bool = True) -> np.ndarray:
        """The next band's plates (``check=False``: the coverages are known to be valid). After a
        band failed, the object is spent: ``RuntimeError``."""
        if self._spent:
            raise RuntimeError("FMBands: a band failed part-way; screen the page again with a new FMBands")
        arr = np.asarray(cmyk)
        if arr.dtype not in (np.float32, np.float64):
            arr = np.asarray(as_float_image(arr, "cmyk", ndim=(3,)), dtype=np.float64)
        if check:
            _check_coverages(arr, "FMBands")
        if arr.ndim != 3 or arr.shape[1:] != (self.width, 4):
            raise ValueError(f"FMBands: expected a band of shape (rows, {self.width}, 4), got {arr.shape}")
        out = np.empty(arr.shape, dtype=np.bool_)
        if self._rows is None:
            _blue_noise(arr, self.rows_done, 0, self.size, self.seed, out, self.ink)
        else:
            from colorproc.parallel import run_in_batches

            def plates(a, b):
                for k in range(a, b):
                    _store(self._rows[k].push(1.0 - arr[:, :, k]), out[:, :, k], self.ink)

            try:
                run_in_batches(4, plates, 1, threads=self.threads)
            except BaseException:
                self._spent = True
                raise
        self.rows_done += arr.shape[0]
        return out


def _check_origin(origin):
    try:
        y0, x0 = (int(v) for v in origin)
    except (TypeError, ValueError):
        raise ValueError(f"screen_cmyk_fm: origin must be two integers (y0, x0), got {origin!r}") from None
    if y0 < 0 or x0 < 0:
        raise ValueError(f"screen_cmyk_fm: origin must be non-negative, got {origin!r}")
    return y0, x0


def screen_cmyk_fm(cmyk, method: str = "blue-noise", *, origin=(0, 0), size: int = 64, seed: int = 0,
                   ink: bool = False) -> np.ndarray:
    """FM-screen the four plates of ``cmyk`` ((H, W, 4) ink coverages in [0, 1]; NaN or values
    outside raise :class:`colorproc.ImageValueError`). Returns (H, W, 4) bool, True = paper, False
    = ink (``ink=True``: the complement, the bits plate files store). See the
    module docstring for the methods; ``size`` and ``seed`` choose the blue-noise mask, ``seed``
    also Zhou-Fang's threshold noise."""
    arr = as_float_image(cmyk, "cmyk", ndim=(3,))
    _check_coverages(arr, "screen_cmyk_fm")
    y0, x0 = _check_origin(origin)
    key = _method_key(method)
    H, W = arr.shape[:2]
    if key == "blue-noise":
        out = np.empty((H, W, 4), dtype=np.bool_)
        _blue_noise(arr, y0, x0, size, seed, out, bool(ink))
        return out
    from .diffusion import error_diffusion, variable_method

    if (y0, x0) != (0, 0):
        raise ValueError("screen_cmyk_fm: error diffusion runs over the whole plate and cannot be tiled "
                         f"(origin must be (0, 0), got {origin!r})")
    if variable_method(key) is not None:
        return FMBands(W, key, seed=seed, ink=ink).push(arr, check=False)
    out = np.empty((H, W, 4), dtype=np.bool_)
    try:
        for k in range(4):
            _store(error_diffusion(1.0 - arr[:, :, k], key), out[:, :, k], ink)
    except ValueError as exc:
        if "unknown" in str(exc).lower():
            raise ValueError(f"screen_cmyk_fm: unknown method {method!r}; use one of {', '.join(FM_METHODS)} "
                             "or an error-diffusion name (halftone.DIFFUSION_KERNELS, 'ostromoukhov')") from None
        raise
    return out
