"""Printer model: Neugebauer primaries of coated offset stock with Yule-Nielsen optical dot gain.

Primaries
---------
The 16 Neugebauer primaries (paper and every combination of C, M, Y, K solids) are CIELAB values,
illuminant D50, 2 degree observer, measured on white backing (ISO 13655), from the characterised
reference printing condition of ISO 12647-2:2004/Amd 1:2007, paper types 1 and 2 (gloss and matte
coated), whose data set is FOGRA39 (FOGRA39L, the basis of the ISOcoated_v2 profiles):

=========== ======= ======= =======  =============================================
primary       L*      a*      b*     source
=========== ======= ======= =======  =============================================
paper        95.0     0.0    -2.0    ISO 12647-2:2004/Amd 1:2007, PT 1/2, white backing
C            55.0   -37.0   -50.0    same table
M            48.0    74.0    -3.0    same table
Y            89.0    -5.0    93.0    same table
K            16.0     0.0     0.0    same table
M+Y (red)    47.0    68.0    48.0    same table
C+Y (green)  50.0   -65.0    27.0    same table
C+M (blue)   24.0    22.0   -46.0    same table
=========== ======= ======= =======  =============================================

The standard gives no three-colour or black overprints. They are DERIVED here, multiplicatively in
linear XYZ relative to paper (each ink a filter: ``XYZ = paper * prod(XYZ_ink / paper)``):
C+M+Y from the blue overprint and the yellow solid (``CM * Y / paper``). Every combination with K is
K-dominated: black is treated as opaque, so K over anything is the standard's K solid (a plain
multiplicative rule made K+M about L* 4, far darker than real presses print it).

Conversion: Lab (D50) to XYZ (D50), Bradford chromatic adaptation D50 -> D65
(:func:`colorproc.cie.lab_d50_to_xyz_d65`), then the sRGB matrix of :mod:`colorproc.cie` (linear
sRGB; the print's colours are absolute: paper is a little darker and bluer than the display's white,
and the cyan solid lies outside sRGB, so its linear red is negative).

Simulation
----------
:func:`simulate_print` gives every device pixel the primary of its ink combination and averages with
the Yule-Nielsen model over the area each output pixel covers (a box filter from ``dpi`` to
``view_ppi``): ``XYZ = mean(XYZ_primary ** (1 / n)) ** n`` per XYZ component (always positive; the
linear RGB is taken afterwards). :func:`contone_prediction` is the model's expectation for a flat
patch of contone coverages: the Demichel-weighted Neugebauer model with the same exponent,
``XYZ = (sum_i w_i XYZ_i ** (1 / n)) ** n`` with ``w_i`` the products of ``c`` or ``1 - c`` per ink;
given the screens' measured overlap (``overlap=``, :mod:`halftone.press.overlap`), ``w_i`` are the areas the
screens really give each combination (rotated AM rosettes depart from Demichel's products by up to
1.6 CIEDE2000 on four-ink patches at 600 dpi).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from colorproc.areas import area_mean
from colorproc.cie import LINEAR_RGB_FROM_XYZ, lab_d50_to_xyz_d65, xyz_d65_to_lab_d50
from colorproc.jit import njit
from colorproc.parallel import run_kernel
from colorproc.transfer import linear_to_srgb

from .overlap import add_departure, overlap_args

__all__ = [
    "STANDARD_PRIMARIES_LAB",
    "PRIMARIES_LAB",
    "PRIMARY_SOURCE",
    "PRIMARIES_XYZ",
    "PRIMARIES_LINEAR_RGB",
    "Simulation",
    "combination_index",
    "contone_prediction",
    "contone_xyz",
    "check_primaries",
    "simulate_print",
]

PRIMARY_SOURCE = (
    "ISO 12647-2:2004/Amd 1:2007 characterised printing condition for paper types 1/2 (coated), "
    "data set FOGRA39 (FOGRA39L); CIELAB D50, 2 deg, white backing. C+M+Y derived multiplicatively in "
    "linear XYZ (CM * Y / paper) and every overprint with K taken as the K solid (not in the standard)."
)

#: The values the standard tabulates, keyed by the inks present (a string of "CMYK" letters, "" = paper).
STANDARD_PRIMARIES_LAB = {
    "": (95.0, 0.0, -2.0),
    "C": (55.0, -37.0, -50.0),
    "M": (48.0, 74.0, -3.0),
    "Y": (89.0, -5.0, 93.0),
    "K": (16.0, 0.0, 0.0),
    "MY": (47.0, 68.0, 48.0),
    "CY": (50.0, -65.0, 27.0),
    "CM": (24.0, 22.0, -46.0),
}

def combination_index(c: int, m: int, y: int, k: int) -> int:
    """Index of an ink combination in the primary tables: ``8 c + 4 m + 2 y + k`` (bits)."""
    return 8 * int(c) + 4 * int(m) + 2 * int(y) + int(k)


def _build():
    std = {key: lab_d50_to_xyz_d65(v) for key, v in STANDARD_PRIMARIES_LAB.items()}
    paper = std[""]
    xyz = np.empty((16, 3))
    names = []
    for i in range(16):
        c, m, y, k = (i >> 3) & 1, (i >> 2) & 1, (i >> 1) & 1, i & 1
        key = "C" * c + "M" * m + "Y" * y
        if key in std:
            base = std[key]
        else:  # CMY: the blue overprint filtered by yellow
            base = std["CM"] * std["Y"] / paper
        if k:  # K-dominated: opaque black
            base = std["K"]
        xyz[i] = base
        names.append(key + "K" * k)
    return xyz, names


PRIMARIES_XYZ, _NAMES = _build()
#: Lab (D50) of all 16 primaries, keyed by the inks present ("" = paper, "CMYK" = all four).
PRIMARIES_LAB = {n: tuple(float(v) for v in xyz_d65_to_lab_d50(PRIMARIES_XYZ[i])) for i, n in enumerate(_NAMES)}
#: Linear sRGB of the 16 primaries (index :func:`combination_index`).
PRIMARIES_LINEAR_RGB = PRIMARIES_XYZ @ LINEAR_RGB_FROM_XYZ.T
for _a in (PRIMARIES_XYZ, PRIMARIES_LINEAR_RGB):
    _a.setflags(write=False)


class Simulation(NamedTuple):
    """A simulated print: linear sRGB (unclipped, float32), encoded sRGB (clipped to [0, 1], float32)
    and XYZ (D65-adapted, float32)."""

    linear_rgb: np.ndarray
    srgb: np.ndarray
    xyz: np.ndarray


def _finish(xyz) -> Simulation:
    xyz = np.asarray(xyz, dtype=np.float64)
    lin = xyz @ LINEAR_RGB_FROM_XYZ.T
    srgb = linear_to_srgb(np.clip(lin, 0.0, 1.0))
    return Simulation(lin.astype(np.float32), np.asarray(srgb, dtype=np.float32), xyz.astype(np.float32))


def check_primaries(primaries, who: str = "primaries") -> np.ndarray:
    """The 16 Neugebauer primaries' XYZ (D65-adapted, rows :func:`combination_index`) as a
    read-only float64 (16, 3) array; None means the standard :data:`PRIMARIES_XYZ`."""
    if primaries is None:
        return PRIMARIES_XYZ
    arr = np.array(primaries, dtype=np.float64)
    if arr.shape != (16, 3) or not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise ValueError(f"{who}: expected (16, 3) positive finite XYZ values (one row per ink combination), "
                         f"got shape {arr.shape}")
    arr.flags.writeable = False
    return arr


def _check_n(yn_n):
    n = float(yn_n)
    if not np.isfinite(n) or n < 1.0:
        raise ValueError(f"yn_n: expected a Yule-Nielsen exponent >= 1, got {yn_n!r}")
    return n


def simulate_print(plates, dpi, *, yn_n: float = 1.7, view_ppi=None, primaries=None) -> Simulation:
    """Simulate the print of screened plates.

    Parameters
    ----------
    plates : array_like, shape (H, W, 4), bool
        C, M, Y, K plates at device resolution, True = ink (as :func:`halftone.screen_cmyk` gives with ``ink=True``).
    dpi : float
        Device resolution of the plates.
    yn_n : float
        Yule-Nielsen exponent n >= 1 (1 = no optical dot gain, Murray-Davies).
    view_ppi : float, optional
        Resolution of the output: each output pixel is the Yule-Nielsen average over the device pixels
        it covers (box filter, fractional edge pixels weighted by area). None: device resolution (one
        output pixel per device pixel, the primaries themselves).
    primaries : array_like (16, 3), optional
        The printer's Neugebauer primaries (XYZ, D65-adapted; e.g. from an ICC profile,
        :func:`halftone.press.icc.profile_primaries`); default :data:`PRIMARIES_XYZ`.

    Returns
    -------
    Simulation
        ``(linear_rgb, srgb, xyz)``, each ``(h, w, 3)`` float32 with
        ``h = round(H * view_ppi / dpi)`` (at least 1).
    """
    arr = np.asarray(plates)
    if arr.ndim != 3 or arr.shape[2] != 4:
        raise ValueError(f"simulate_print: plates must be (H, W, 4) (C, M, Y, K), got shape {arr.shape}")
    if arr.dtype != np.bool_:
        if not np.all((arr == 0) | (arr == 1)):
            raise ValueError("simulate_print: plates must be bool or exactly 0/1 (True = ink)")
        arr = arr.astype(bool)
    dpi = float(dpi)
    if not np.isfinite(dpi) or dpi <= 0:
        raise ValueError(f"simulate_print: dpi must be positive, got {dpi}")
    n = _check_n(yn_n)
    prim = check_primaries(primaries, "simulate_print")
    H, W = arr.shape[:2]
    if view_ppi is None:
        return _finish(prim[_combinations(arr)])
    view_ppi = float(view_ppi)
    if not np.isfinite(view_ppi) or view_ppi <= 0 or view_ppi > dpi:
        raise ValueError(f"simulate_print: view_ppi must be in (0, dpi], got {view_ppi}")
    out_h = max(1, int(round(H * view_ppi / dpi)))
    out_w = max(1, int(round(W * view_ppi / dpi)))
    avg = yule_nielsen_means(arr, (out_h, out_w), n, prim)
    return _finish(np.maximum(avg, 0.0) ** n)


def _combinations(plates: np.ndarray) -> np.ndarray:
    """Each device pixel's ink combination, the index of its Neugebauer primary (uint8)."""
    return (plates[..., 0].astype(np.uint8) << 3) | (plates[..., 1].astype(np.uint8) << 2) \
        | (plates[..., 2].astype(np.uint8) << 1) | plates[..., 3].astype(np.uint8)


def yule_nielsen_means(plates, shape, yn_n: float = 1.7, primaries=None) -> np.ndarray:
    """The mean XYZ^(1/n) of the device pixels under each cell of a ``shape`` (h, w) grid laid over
    ``plates`` ((H, W, 4) bool, True = ink; a box, fractional edge pixels weighted by area:
    :func:`colorproc.areas.area_mean`): the
    simulated print before its Yule-Nielsen power n (:func:`simulate_print` raises it), what the
    viewing stage filters (:mod:`halftone.press.viewing`). float32 ``(h, w, 3)``."""
    n = _check_n(yn_n)
    lut = (check_primaries(primaries, "yule_nielsen_means") ** (1.0 / n)).astype(np.float32)
    return area_mean(lut[_combinations(np.asarray(plates, bool))], int(shape[0]), int(shape[1]))


def contone_prediction(cmyk, yn_n: float = 1.7, primaries=None, overlap=None) -> Simulation:
    """The printer model's colour for flat patches of contone coverage (Demichel-weighted
    Yule-Nielsen-modified Neugebauer; with ``overlap``, the combination areas corrected by the
    screens' measured overlap, :mod:`halftone.press.overlap`).

    Parameters
    ----------
    cmyk : array_like, shape (..., 4)
        Ink coverages in [0, 1].
    yn_n : float
        Yule-Nielsen exponent.
    primaries : array_like, optional
        The 16 primaries' XYZ (default :data:`PRIMARIES_XYZ`).
    overlap : halftone.press.overlap.InkOverlap, optional
        How the screens' dots overlap (:func:`halftone.press.overlap.screen_overlap`); None: Demichel.

    Returns
    -------
    Simulation
        ``(linear_rgb, srgb, xyz)`` of shape ``(..., 3)``.

    Examples
    --------
    >>> sim = contone_prediction([0.0, 0.0, 0.0, 0.0])
    >>> [round(v, 2) + 0.0 for v in xyz_d65_to_lab_d50(sim.xyz.astype(float)).tolist()]
    [95.0, 0.0, -2.0]
    """
    return _finish(contone_xyz(cmyk, yn_n, primaries, "contone_prediction", overlap))


def contone_xyz(cmyk, yn_n: float = 1.7, primaries=None, who: str = "contone_xyz", overlap=None) -> np.ndarray:
    """The XYZ (D65, float64, shape ``(..., 3)``) of :func:`contone_prediction` alone."""
    c = np.asarray(cmyk, dtype=np.float64)
    if c.shape[-1:] != (4,):
        raise ValueError(f"{who}: cmyk must have 4 channels last, got shape {c.shape}")
    if not np.all(np.isfinite(c)) or c.min(initial=0) < 0 or c.max(initial=0) > 1:
        raise ValueError(f"{who}: coverages must be finite and in [0, 1]")
    n = _check_n(yn_n)
    root = np.ascontiguousarray(check_primaries(primaries, who) ** (1.0 / n))
    flat = np.ascontiguousarray(c.reshape(-1, 4))
    acc = np.empty((flat.shape[0], 3))
    table, r = overlap_args(overlap, root)
    run_kernel(_demichel, flat, acc, root, table, r)
    return acc.reshape(c.shape[:-1] + (3,)) ** n


@njit(cache=True, nogil=True, error_model="numpy")
def _demichel(c, acc, root, table, r, i0, i1):  # pragma: no cover - compiled
    """Rows ``i0 .. i1 - 1``: the sum over the 16 ink combinations of their Demichel weight times the
    primary's XYZ^(1/n), plus the overlap table's departure (:func:`halftone.press.overlap.add_departure`;
    none for a 1-node table). x / 0: inf or NaN (numpy's error model)."""
    measured = table.shape[0] >= 2
    for p in range(i0, i1):
        c0, c1, c2, c3 = c[p, 0], c[p, 1], c[p, 2], c[p, 3]
        x = y = z = 0.0
        for i in range(16):
            w = 1.0
            w = w * (c0 if (i >> 3) & 1 else 1.0 - c0)
            w = w * (c1 if (i >> 2) & 1 else 1.0 - c1)
            w = w * (c2 if (i >> 1) & 1 else 1.0 - c2)
            w = w * (c3 if i & 1 else 1.0 - c3)
            x += w * root[i, 0]
            y += w * root[i, 1]
            z += w * root[i, 2]
        acc[p, 0] = x
        acc[p, 1] = y
        acc[p, 2] = z
        if measured:
            add_departure(c[p], table, r, acc[p], acc[p, :, None], False)
