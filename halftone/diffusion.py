"""Error diffusion: quantise each pixel and spread its error over the pixels not yet visited.

Light intensities (0 = black, 1 = white); bi-level outputs are bool (True = white, no ink; False =
a black dot), outputs of more levels hold exactly the levels ``k / (levels - 1)``. Pixels are visited
row by row, left to right (raster order), or alternately right to left on odd rows
(``serpentine=True``, the kernel mirrored). Each pixel goes to the nearest output level (ties to the
darker); error pushed past the image's edges is dropped.

Kernels (weights over the divisor; ``*`` is the current pixel)::

    floyd-steinberg   . * 7 / 3 5 1                                   / 16
    jarvis-judice-ninke  . . * 7 5 / 3 5 7 5 3 / 1 3 5 3 1            / 48
    stucki            . . * 8 4 / 2 4 8 4 2 / 1 2 4 2 1               / 42
    burkes            . . * 8 4 / 2 4 8 4 2                           / 32
    sierra            . . * 5 3 / 2 4 5 4 2 / . 2 3 2 .               / 32
    sierra-2          . . * 4 3 / 1 2 3 2 1                           / 16
    sierra-lite       . * 2 / 1 1 .                                   / 4
    atkinson          . * 1 1 / 1 1 1 . / . 1 . .                     / 8   (6/8 of the error)

``linear=True`` decodes the (sRGB-encoded) input to linear light with
:func:`colorproc.srgb_to_linear`, chooses levels and diffuses the error in linear light (against the
linear values of the output levels), and writes the encoded output levels: a flat patch then keeps
its mean *light*, which is what the eye averages. ``integer=True`` reproduces Pillow's
``Image.convert("1")`` arithmetic on 8-bit values (see :func:`error_diffusion`).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from . import _kernels as K
from ._validate import MAX_LEVELS, as_light_image, check_range, unknown_name

__all__ = ["DiffusionKernel", "DIFFUSION_KERNELS", "DIFFUSION_ALIASES", "VARIABLE_METHODS",
           "VariableRows", "diffusion_kernel", "error_diffusion", "variable_method"]


@dataclass(frozen=True)
class DiffusionKernel:
    """An error-diffusion kernel: neighbour offsets ``(dy, dx)`` with integer weights / ``divisor``."""

    name: str
    offsets: tuple[tuple[int, int], ...]
    weights: tuple[int, ...]
    divisor: int

    @property
    def fractions(self) -> np.ndarray:
        """float64 fractions of the error given to each neighbour."""
        return np.array(self.weights, dtype=np.float64) / self.divisor

    def as_arrays(self):
        dy = np.array([o[0] for o in self.offsets], dtype=np.int64)
        dx = np.array([o[1] for o in self.offsets], dtype=np.int64)
        return dy, dx


def _k(name: str, rows: list[list[int]], divisor: int) -> DiffusionKernel:
    """Build a kernel from rows written with the current pixel at row 0, column ``width // 2``."""
    width = len(rows[0])
    c = width // 2
    offsets, weights = [], []
    for dy, row in enumerate(rows):
        assert len(row) == width
        for j, wgt in enumerate(row):
            if wgt:
                offsets.append((dy, j - c))
                weights.append(wgt)
    return DiffusionKernel(name, tuple(offsets), tuple(weights), divisor)


DIFFUSION_KERNELS: dict[str, DiffusionKernel] = {
    k.name: k
    for k in (
        _k("floyd-steinberg", [[0, 0, 7], [3, 5, 1]], 16),
        _k("jarvis-judice-ninke", [[0, 0, 0, 7, 5], [3, 5, 7, 5, 3], [1, 3, 5, 3, 1]], 48),
        _k("stucki", [[0, 0, 0, 8, 4], [2, 4, 8, 4, 2], [1, 2, 4, 2, 1]], 42),
        _k("burkes", [[0, 0, 0, 8, 4], [2, 4, 8, 4, 2]], 32),
        _k("sierra", [[0, 0, 0, 5, 3], [2, 4, 5, 4, 2], [0, 2, 3, 2, 0]], 32),
        _k("sierra-2", [[0, 0, 0, 4, 3], [1, 2, 3, 2, 1]], 16),
        _k("sierra-lite", [[0, 0, 2], [1, 1, 0]], 4),
        _k("atkinson", [[0, 0, 0, 1, 1], [0, 1, 1, 1, 0], [0, 0, 1, 0, 0]], 8),
    )
}

#: Other spellings users know, mapped to the names of :data:`DIFFUSION_KERNELS`.
DIFFUSION_ALIASES: dict[str, str] = {
    "fs": "floyd-steinberg",
    "floyd": "floyd-steinberg",
    "floydsteinberg": "floyd-steinberg",
    "floyd_steinberg": "floyd-steinberg",
    "jjn": "jarvis-judice-ninke",
    "jarvis": "jarvis-judice-ninke",
    "jarvis-judice-ninke": "jarvis-judice-ninke",
    "sierra3": "sierra",
    "sierra-3": "sierra",
    "sierra2": "sierra-2",
    "two-row-sierra": "sierra-2",
    "sierra-two-row": "sierra-2",
    "sierralite": "sierra-lite",
    "sierra-2-4a": "sierra-lite",
}


#: Variable-coefficient methods (see :mod:`halftone.varcoeff`), serpentine by default.
VARIABLE_METHODS: tuple[str, ...] = ("ostromoukhov", "zhou-fang")

_VARIABLE_ALIASES = {
    "ostromoukhov": "ostromoukhov", "ostro": "ostromoukhov", "varcoeff": "ostromoukhov",
    "zhou-fang": "zhou-fang", "zhoufang": "zhou-fang", "tmed": "zhou-fang",
}


def variable_method(name) -> str | None:
    """The canonical name of a variable-coefficient method (or alias), else None."""
    key = str(name).strip().lower().replace("_", "-").replace(" ", "-")
    return _VARIABLE_ALIASES.get(key, _VARIABLE_ALIASES.get(key.replace("-", "")))


def diffusion_kernel(name: str) -> DiffusionKernel:
    """The kernel of a name or alias (case, blanks and ``_`` / ``-`` differences ignored)."""
    key = str(name).strip().lower().replace("_", "-").replace(" ", "-")
    key = DIFFUSION_ALIASES.get(key, DIFFUSION_ALIASES.get(key.replace("-", ""), key))
    if key not in DIFFUSION_KERNELS:
        valid = (list(DIFFUSION_KERNELS) + list(VARIABLE_METHODS)
                 + [a for a in DIFFUSION_ALIASES if a not in DIFFUSION_KERNELS])
        raise unknown_name("error-diffusion method", name, valid)
    return DIFFUSION_KERNELS[key]


def _user_kernel(kernel) -> tuple[DiffusionKernel, np.ndarray]:
    """A user kernel: its integer form (divisor 0 when the fractions are not exact ratios) and the
    fractions as given, which the float path uses."""
    w = np.asarray(kernel, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] % 2 == 0 or not np.all(np.isfinite(w)):
        raise ValueError(
            f"kernel: expected a finite 2-D array of error fractions with an odd number of columns "
            f"(current pixel at row 0, centre column), got shape {w.shape}"
        )
    c = w.shape[1] // 2
    if np.any(w[0, : c + 1] != 0):
        raise ValueError("kernel: entries at or left of the current pixel on row 0 must be zero")
    offsets, fr = [], []
    for dy in range(w.shape[0]):
        for j in range(w.shape[1]):
            if w[dy, j]:
                offsets.append((dy, j - c))
                fr.append(Fraction(float(w[dy, j])).limit_denominator(1 << 16))
    if not offsets:
        raise ValueError("kernel: all weights are zero")
    den = 1
    for f in fr:
        den = den * f.denominator // np.gcd(den, f.denominator)
    weights = tuple(int(f * den) for f in fr)
    exact = all(
        abs(wi / den - float(w[dy, c + dx])) <= 1e-12 for wi, (dy, dx) in zip(weights, offsets)
    )
    given = np.array([w[dy, c + dx] for dy, dx in offsets], dtype=np.float64)
    return DiffusionKernel("custom", tuple(offsets), weights, den if exact else 0), given


def _is_fs(kern: DiffusionKernel) -> bool:
    """Is this Floyd-Steinberg's kernel (named or given by the user), for the fast path?"""
    fs = DIFFUSION_KERNELS["floyd-steinberg"]
    return (kern.offsets, kern.weights, kern.divisor) == (fs.offsets, fs.weights, fs.divisor)


_FIXED_SLOTS = {
    4: ((0, 1), (1, -1), (1, 0), (1, 1)),
    6: ((0, 1), (0, 2), (1, -1), (1, 0), (1, 1), (2, 0)),
    7: ((0, 1), (0, 2), (1, -2), (1, -1), (1, 0), (1, 1), (1, 2)),
    12: ((0, 1), (0, 2), (1, -2), (1, -1), (1, 0), (1, 1), (1, 2),
         (2, -2), (2, -1), (2, 0), (2, 1), (2, 2)),
}


def _fixed_weights(kern: DiffusionKernel, fr: np.ndarray):
    """The weight tuple of :func:`_kernels.fixed_diffuse` for this kernel (the smallest layout its
    neighbours fit, zeros elsewhere), or None when they fit none (the generic kernel then runs)."""
    got = {tuple(map(int, o)): float(f) for o, f in zip(kern.offsets, fr)}
    for n in (4, 6, 7, 12):
        slots = _FIXED_SLOTS[n]
        if set(got) <= set(slots):
            return tuple(got.get(o, 0.0) for o in slots)
    return None


def error_diffusion(
    image,
    method: str = "floyd-steinberg",
    serpentine: bool | None = None,
    linear: bool = False,
    levels: int = 2,
    kernel=None,
    *,
    integer: bool = False,
    seed: int = 0,
    threads: int | None = None,
) -> np.ndarray:
    """Halftone by error diffusion.

    Parameters
    ----------
    image : array_like
        ``(H, W)`` or ``(H, W, C)`` light intensities (0 = black, 1 = white), gamma-encoded sRGB
        values as files hold them; channels are diffused independently. Domain [0, 1] (values outside
        are clipped first, with a :class:`colorproc.ClippingWarning`); NaN raises
        :class:`colorproc.ImageValueError`. Integer input is scaled from its full range.
    method : str
        A name of :data:`DIFFUSION_KERNELS` or an alias (``"fs"``, ``"jjn"``, ``"sierra2"``...), or a
        variable-coefficient method of :data:`VARIABLE_METHODS`: ``"ostromoukhov"`` (SIGGRAPH 2001)
        or ``"zhou-fang"`` (SIGGRAPH 2003, threshold modulation); bi-level only, see
        :mod:`halftone.varcoeff`.
    serpentine : bool, optional
        Alternate the direction of the rows (odd rows right to left, kernel mirrored). Default: off
        for the fixed kernels, on for the variable-coefficient methods (part of their definition).
    linear : bool
        Choose the levels and diffuse the error in linear light (see the module docstring).
    levels : int
        Output levels per channel (at least 2), equally spaced in the encoded values.
    kernel : array_like, optional
        A user kernel instead of ``method``'s: 2-D fractions of the error per neighbour with the
        current pixel at row 0 and the centre column (odd width), zero at and left of it on row 0,
        for example ``np.array([[0, 0, 7], [3, 5, 1]]) / 16``. The weights need not sum to 1.
    integer : bool
        Pillow's arithmetic (bi-level only, not with ``linear``): the input is taken as 8-bit values
        (``round(255 I)``), each pixel reads ``v = clamp(value + trunc(sum(e w) / divisor), 0, 255)``,
        is white where ``v > 128`` and spreads ``e = v - 0 or 255`` with the integer weights. With
        ``method="floyd-steinberg"`` this gives Pillow's ``Image.convert("1")`` bit for bit. A user
        kernel must then have rational weights (denominator up to 65536).
    seed : int
        Seed of Zhou-Fang's threshold modulation (:func:`halftone.varcoeff.threshold_noise`, a
        counter-based hash of the seed and the pixel position): the same seed gives the same
        halftone. Ignored by the other methods.
    threads : int, optional
        Threads for bi-level fixed kernels in raster order (not serpentine; Floyd-Steinberg and every
        named kernel, the float arithmetic and Floyd-Steinberg's integer one): rows in bands of four
        on a wavefront, each band a few pixels behind the one above (:mod:`halftone._wavefront`), the
        same bits for any count. Default (None): numba's thread count for images of
        :data:`THREADED_PIXELS` or more, else 1; 0 means numba's thread count, 1 the calling thread
        alone. On two idle cores at 2048 x 2048: Floyd-Steinberg 1.5x, Jarvis-Judice-Ninke 1.9x; a
        core busy with other work makes the bands wait for each other (then pass 1). The
        variable-coefficient methods (serpentine: each row needs the whole row above) prepare rows
        on a second thread ahead of the diffusing one (:func:`halftone._wavefront.varcoeff_pipelined`),
        the same bits. Multi-level, serpentine fixed kernels and user kernels outside the fast
        layouts run on one thread.

    Returns
    -------
    numpy.ndarray
        Same shape. Bi-level (the default): bool, ``True`` = white (no ink), ``False`` = black (a dot),
        the package's one polarity. More levels: float32 for float32 input, float64 otherwise, exactly
        the values ``k / (levels - 1)``.

    Examples
    --------
    >>> import numpy as np
    >>> out = error_diffusion(np.full((6, 6), 0.5))
    >>> out.dtype
    dtype('bool')
    >>> out[2:5, 2:5].astype(int)
    array([[0, 1, 0],
           [1, 0, 1],
           [0, 1, 0]])
    """
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 2:
        raise ValueError(f"error_diffusion: levels must be an integer >= 2, got {levels!r}")
    if levels > MAX_LEVELS:
        raise ValueError(f"error_diffusion: levels = {levels} is over the limit of {MAX_LEVELS} (16 bits)")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
                                or threads < 0):
        raise ValueError(f"error_diffusion: threads must be None or an integer >= 0, got {threads!r}")
    if threads is None or threads == 0:
        import numba

        size = int(np.prod(np.shape(image)[:2])) if np.ndim(image) >= 2 else 0
        threads = numba.get_num_threads() if threads == 0 or size >= THREADED_PIXELS else 1
    var = variable_method(method) if kernel is None else None
    if var is not None:
        if levels != 2 or integer:
            raise ValueError(f"error_diffusion: {var!r} is bi-level float diffusion (levels=2, integer=False)")
        return _variable(image, var, True if serpentine is None else bool(serpentine), bool(linear), seed,
                         threads)
    serpentine = bool(serpentine)
    if kernel is not None:
        kern, fr = _user_kernel(kernel)
    else:
        kern = diffusion_kernel(method)
        fr = kern.fractions
    # bi-level Floyd-Steinberg has its own kernel (same bits, about 5x faster; see _kernels.fs_diffuse)
    fast = levels == 2 and _is_fs(kern)
    # other bi-level float kernels whose neighbours fit _kernels.fixed_diffuse (every named one)
    wfix = _fixed_weights(kern, fr) if levels == 2 and not fast and not integer else None
    # the fast float kernels clamp and check the values in their own pass
    fused_check = (fast or wfix is not None) and not integer and not linear
    # bi-level Floyd-Steinberg reads 8-bit input as it is (v / 255 in float64, as as_light_image
    # gives it), without a float64 copy of the image (the other kernels take the copy: one compiled
    # set of them, not two)
    raw8 = fast and fused_check and _is_raw8(image)
    arr = image if raw8 else as_light_image(image, check=not fused_check)
    dy, dx = kern.as_arrays()
    serp = bool(serpentine)
    # bi-level results are bool (True = white); the bi-level kernels write its bytes (uint8 0 / 1)
    odt = np.bool_ if levels == 2 else arr.dtype
    out = np.empty(arr.shape, dtype=odt)
    planes = [arr] if arr.ndim == 2 else [arr[..., c] for c in range(arr.shape[2])]
    if raw8:
        planes = [np.ascontiguousarray(p) for p in planes]  # one byte a pixel; one compiled layout
    outs = [out] if arr.ndim == 2 else [np.empty(arr.shape[:2], dtype=odt) for _ in planes]
    bytes_of = [o.view(np.uint8) if levels == 2 else o for o in outs]
    if integer:
        if levels != 2 or linear:
            raise ValueError(
                "error_diffusion: integer=True is bi-level and gamma-unaware (levels=2, linear=False)"
            )
        if kern.divisor == 0:
            raise ValueError("error_diffusion: integer=True needs a kernel with rational weights")
        wi = np.array(kern.weights, dtype=np.int64)
        for p, o in zip(planes, bytes_of):
            u8 = np.rint(np.clip(p, 0, 1) * 255.0).astype(np.uint8)
            if fast:
                _fs(u8, o, np.zeros(u8.shape[1] + 2, dtype=np.int64), serp, 0.5, 0.0, 1.0, threads)
            else:
                K.diffuse_int8(u8, o, dy, dx, wi, np.int64(kern.divisor), serp)
    else:
        lv_out = np.arange(levels, dtype=np.float64) / (levels - 1)
        if linear:
            from colorproc import srgb_to_linear

            lv_work = np.asarray(srgb_to_linear(lv_out), dtype=np.float64)
        else:
            lv_work = lv_out
        mids = (lv_work[:-1] + lv_work[1:]) / 2
        flag = False
        mid, lo, hi = float(mids[0]), float(lv_work[0]), float(lv_work[1])
        # the bi-level fast kernels work in the levels 0 and 1 (linear light maps them to themselves)
        assert not (fast or wfix is not None) or (lo, hi) == (0.0, 1.0), (lo, hi)
        for p, o, ob in zip(planes, outs, bytes_of):
            if fused_check:
                work = p
            else:
                work = np.clip(p, 0, 1)
                if linear:
                    work = srgb_to_linear(work)
                work = np.ascontiguousarray(work)
            if fast:
                flag |= _fs(work, ob, np.zeros(work.shape[1] + 2), serp, mid, lo, hi, threads)
            elif wfix is not None:
                if _wavefront_threads(serp, threads, work) > 1:
                    from ._wavefront import fixed_diffuse_threads

                    flag |= fixed_diffuse_threads(work, ob, wfix, mid, lo, hi, threads)
                else:
                    flag |= K.fixed_diffuse(work, ob, wfix, serp, mid, lo, hi)
            elif levels == 2:  # a user kernel outside the fast layouts: the generic kernel, in floats
                levels_out = np.empty(work.shape, dtype=work.dtype)
                K.diffuse_float(work, levels_out, dy, dx, fr, mids, lv_work, lv_out, serp)
                np.equal(levels_out, 1.0, out=o)
            else:
                K.diffuse_float(work, o, dy, dx, fr, mids, lv_work, lv_out, serp)
        if flag:
            check_range(arr, "image", stacklevel=3)  # raises for NaN; the output is already clipped
    if arr.ndim == 3:
        for c, o in enumerate(outs):
            out[..., c] = o
    return out


#: The byte the bi-level variable-coefficient kernels write for white (the bytes of ``True``).
_WHITE = np.int64(1)

#: From this many pixels on, error diffusion runs on all of numba's threads by default.
THREADED_PIXELS = 1 << 20


def _is_raw8(image) -> bool:
    """A valid 8-bit image (grey or channels last, not empty) that a kernel may read as it is; anything
    else goes through :func:`as_light_image`, which also names what is wrong with it."""
    return isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim in (2, 3) and image.size > 0


def _wavefront_threads(serp, threads: int, img) -> int:
    """Threads for the raster wavefront (:mod:`halftone._wavefront`): 1 for serpentine rows or an
    image of fewer than two bands of four rows."""
    return 1 if serp or img.shape[0] < 8 else int(threads)


def _fs(img, out, line, serp, mid, lo, hi, threads: int) -> bool:
    """Bi-level Floyd-Steinberg (:func:`_kernels.fs_diffuse`), on ``threads`` threads in raster order."""
    if _wavefront_threads(serp, threads, img) > 1:
        from ._wavefront import fs_diffuse_threads

        return fs_diffuse_threads(img, out, line, mid, lo, hi, threads)
    return bool(K.fs_diffuse(img, out, line, serp, mid, lo, hi))


def _variable_tables(method: str, seed):
    """``(tab, amp, key, mod)`` of :func:`halftone._kernels.varcoeff_fixed` for the canonical
    ``method`` (``"ostromoukhov"`` or ``"zhou-fang"``) and Zhou-Fang's noise ``seed``."""
    from . import varcoeff

    mod = method == "zhou-fang"
    key = varcoeff.noise_key(seed) if mod else np.uint64(0)
    if method == "ostromoukhov":
        wtab, strength = varcoeff.ostromoukhov_weights(), np.zeros(256)
    else:
        wtab, strength = varcoeff.zhou_fang_weights(), varcoeff.zhou_fang_strength()
    tab, amp = varcoeff.fixed_tables(wtab, strength)
    return tab, amp, key, mod


class VariableRows:
    """Bi-level variable-coefficient error diffusion (Ostromoukhov, Zhou-Fang; serpentine, as
    :func:`error_diffusion` runs them by default) of an image given in bands of rows from the top:
    each band continues the error the band above left, so the bands together get the bits of
    :func:`error_diffusion` on the whole image, with one error line of the image's width held
    between them.

    ``width``: the image's width in pixels; ``method``: a name or alias of :data:`VARIABLE_METHODS`;
    ``seed``: Zhou-Fang's threshold noise. :meth:`push` diffuses the next band ((rows, width) float32
    or float64 light intensities, 0 = black, 1 = white; NaN raises, values outside [0, 1] are
    clipped with a :class:`colorproc.ClippingWarning`) and returns it as bool (True = white). Bands
    may be pushed from any thread, one at a time.
    """

    def __init__(self, width: int, method: str = "ostromoukhov", *, seed: int = 0):
        canonical = variable_method(method)
        if canonical is None:
            raise unknown_name("variable-coefficient method", method, VARIABLE_METHODS)
        self.method = canonical
        self.width = int(width)
        self._tab, self._amp, self._key, self._mod = _variable_tables(canonical, seed)
        self._line = np.zeros(self.width + 2, dtype=np.int64)
        self.rows_done = 0

    def push(self, light) -> np.ndarray:
        arr = np.asarray(light)
        if arr.dtype not in (np.float32, np.float64):
            raise TypeError(f"VariableRows.push: expected float32 or float64 light intensities, got {arr.dtype}")
        if arr.ndim != 2 or arr.shape[1] != self.width:
            raise ValueError(f"VariableRows.push: expected a band of shape (rows, {self.width}), got {arr.shape}")
        arr = np.ascontiguousarray(arr)
        one = arr.dtype.type(1)
        out = np.empty(arr.shape, dtype=np.bool_)
        flag = K.varcoeff_fixed(arr, np.zeros((0, 0)), out.view(np.uint8), self._tab, self._amp, self._key,
                                self._mod, True, one - one, one, arr.dtype.type(255.0), _WHITE, self._line,
                                self.rows_done)
        self.rows_done += arr.shape[0]
        if flag:
            check_range(arr, "image", stacklevel=3)  # raises for NaN; the output is already clipped
        return out


def _variable(image, method: str, serp: bool, linear: bool, seed, threads: int = 1) -> np.ndarray:
    """Ostromoukhov / Zhou-Fang: weights chosen by each pixel's input level (see halftone.varcoeff)."""
    tab, amp, key, mod = _variable_tables(method, seed)
    # without linear light the kernel clamps, finds the levels and checks the values in its own
    # pass, and reads 8-bit input as it is (v / 255 in float64)
    raw8 = not linear and _is_raw8(image)
    arr = image if raw8 else as_light_image(image, check=linear)
    odt = np.dtype(np.float64) if raw8 else arr.dtype
    out = np.empty(arr.shape, dtype=np.bool_)
    planes = [arr] if arr.ndim == 2 else [arr[..., c] for c in range(arr.shape[2])]
    one = odt.type(1)
    flag = False
    for c, p in enumerate(planes):
        p = np.ascontiguousarray(p)
        if linear:
            from colorproc import srgb_to_linear

            work = np.ascontiguousarray(srgb_to_linear(np.clip(p, 0, 1)), dtype=np.float64)
        else:
            work = np.zeros((0, 0))
        o = np.empty(p.shape, dtype=np.bool_) if arr.ndim == 3 else out
        args = (p, work, o.view(np.uint8), tab, amp, key, mod, serp, one - one, one, odt.type(255.0), _WHITE)
        if threads > 1 and p.shape[0] > 1:
            from ._wavefront import varcoeff_pipelined

            flag |= varcoeff_pipelined(*args)
        else:
            flag |= K.varcoeff_fixed(*args, np.zeros(p.shape[1] + 2, dtype=np.int64), 0)
        if arr.ndim == 3:
            out[..., c] = o
    if flag:
        check_range(arr, "image", stacklevel=3)  # raises for NaN; the output is already clipped
    return out
