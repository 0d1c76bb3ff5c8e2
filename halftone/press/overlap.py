"""How the inks' dots of a screen set overlap, measured: the printer model's correction to Demichel.

The Neugebauer model weights each of the 16 ink combinations by the area it covers. Demichel's
equations take those areas from the coverages alone, as if the plates' dots fell independently of
each other (``area(C and M, no Y, no K) = c m (1 - y)(1 - k)``). Rotated AM screens are not
independent: the rosette of C 15, M 75 and K 45 degrees places the three plates' dots in a fixed
pattern, and with few device pixels per cell the THREE- and four-way overlaps depart from the
products (pairwise overlaps hold to about 6e-4). At 600 dpi, 100 lpi a 50/40/30/30 patch leaves
0.018 more of its area ink-free than Demichel says, and over random four-ink patches the Demichel
prediction is up to 1.6 CIEDE2000 off the screened print even after tone linearisation; dot-on-dot
screens (all plates at one angle) are the extreme case, where C and M at 50 % overlap on 50 % of the
area, not 25 %.

The measurement
---------------
For each device pixel ``p`` of a patch of the screens and each plate ``j``, ``w_j(p)`` is the
coverage at which the pixel inks: the mid-rank of its threshold among the plate's thresholds (so
``w_j`` is uniform on [0, 1]: the coordinates tone linearisation prints in, where requested coverage
is printed coverage; a threshold shared by many pixels, as on the unrotated Y plate's 37-level cells,
gets the centre of its plateau, as the tone curves print it). The joint coverage of a set ``T`` of
inks at coverages ``v`` is the fraction of pixels with ``w_j(p) < v_j`` for every ``j`` in ``T``: a
4-D cumulative histogram, counted exactly at the nodes ``k / (grid - 1)`` of a grid. The table kept
is its departure from independence,

    ``D[k] = F(k) - F_C(k_C) F_M(k_M) F_Y(k_Y) F_K(k_K)``

(``F_j`` the plate's own marginal at the node), and the model's joint coverage of ``T`` is
``prod_{j in T} v_j + D(v_T, 1, ..)`` (multilinear interpolation of ``D`` with the inks outside ``T``
at 1, where ``D`` is the departure of ``T``'s own joint coverage). Single inks and the empty set have
no departure, so tone reproduction stays Demichel's. The 16 combination areas follow by inclusion and
exclusion; the model stays linear in them, so :mod:`halftone.press.printer` and the separation solver add
the departure term ``sum_T D_T(v) r_T`` (``r_T`` the Moebius transform of the primaries'
``XYZ ** (1/n)``) to the Demichel sum, with its exact derivative for the solver.

Measured (tests): 30 random four-ink patches at 600 dpi / 100 lpi screened
at an arbitrary origin, tone-linearised: mean 0.58, max 1.58 CIEDE2000 from the Demichel prediction;
mean 0.20, max 0.76 from this model, whatever the sample (256, 384 or 1024 pixels square); what is
left is the Y plate's quantisation (with the printed staircase in the product: mean 0.07, max 0.21).
A 17-node grid is within 0.02 of a 33-node one.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass, field

import numpy as np

from colorproc.checks import check_choice
from colorproc.jit import njit

__all__ = ["OVERLAP_GRID", "OVERLAP_MODELS", "InkOverlap", "DEMICHEL", "measure_overlap", "screen_overlap",
           "fm_overlap", "overlap_model", "moebius"]

#: Nodes per axis of a measured overlap table.
OVERLAP_GRID = 17
#: Names of :func:`overlap_model`: ``"screen"`` (measured on the screens) and ``"demichel"``.
OVERLAP_MODELS = ("screen", "demichel")


@dataclass(frozen=True, eq=False)
class InkOverlap:
    """A screen set's departure from Demichel's random overlap (see the module notes).

    ``table``: ``(G, G, G, G)`` float64 over C, M, Y, K at the nodes ``k / (G - 1)`` (``G = 1``:
    Demichel, no departure); ``source``: what was measured; ``digest``: a hash of the table (cache keys).
    """

    table: np.ndarray = field(repr=False)
    source: dict
    digest: str

    @property
    def grid(self) -> int:
        return int(self.table.shape[0])

    @property
    def is_demichel(self) -> bool:
        return self.grid < 2

    def describe(self) -> dict:
        if self.is_demichel:
            return {"model": "Demichel (the plates' dots overlap at random)"}
        return {"model": "measured on the screens (halftone.press.overlap): Demichel plus the screens' departure "
                         "from random overlap", "grid": self.grid,
                "max_departure": round(float(np.abs(self.table).max()), 6), **self.source}

    def joint(self, cmyk) -> np.ndarray:
        """Joint coverages ``(..., 16)``: entry ``T`` (bits C=8, M=4, Y=2, K=1) is the area where every
        ink of ``T`` is printed (entry 0 is 1). A plain NumPy evaluation (the reference of the kernels)."""
        v = _check_cmyk(cmyk, "InkOverlap.joint")
        flat = v.reshape(-1, 4)
        out = np.ones((flat.shape[0], 16))
        for T in range(1, 16):
            inks = [j for j in range(4) if (T >> (3 - j)) & 1]
            out[:, T] = np.prod(flat[:, inks], axis=1)
            if len(inks) >= 2 and not self.is_demichel:
                x = np.where(np.array([(T >> (3 - j)) & 1 for j in range(4)], bool), flat, 1.0)
                out[:, T] += _interp4(self.table, x)
        return out.reshape(v.shape[:-1] + (16,))

    def fractions(self, cmyk) -> np.ndarray:
        """Areas ``(..., 16)`` of the 16 ink combinations (entry ``S``: exactly the inks of ``S``)."""
        F = self.joint(cmyk)
        out = np.zeros_like(F)
        for S in range(16):
            for T in range(16):
                if T & S == S:
                    out[..., S] += (-1) ** (bin(T).count("1") - bin(S).count("1")) * F[..., T]
        return out


#: The classic model: no departure.
DEMICHEL = InkOverlap(np.zeros((1, 1, 1, 1)), {}, "demichel")


def _check_cmyk(cmyk, who):
    v = np.asarray(cmyk, dtype=np.float64)
    if v.shape[-1:] != (4,):
        raise ValueError(f"{who}: cmyk must have 4 channels last, got shape {v.shape}")
    if not np.all(np.isfinite(v)) or v.min(initial=0) < 0 or v.max(initial=0) > 1:
        raise ValueError(f"{who}: coverages must be finite and in [0, 1]")
    return v


def _interp4(table, x):
    G = table.shape[0]
    pos = np.clip(x, 0.0, 1.0) * (G - 1)
    i0 = np.minimum(pos.astype(np.int64), G - 2)
    f = pos - i0
    acc = np.zeros(x.shape[0])
    for c in range(16):
        b = [(c >> (3 - j)) & 1 for j in range(4)]
        w = np.ones(x.shape[0])
        for j in range(4):
            w *= f[:, j] if b[j] else 1.0 - f[:, j]
        acc += w * table[i0[:, 0] + b[0], i0[:, 1] + b[1], i0[:, 2] + b[2], i0[:, 3] + b[3]]
    return acc


def _midranks(t) -> np.ndarray:
    t = np.asarray(t).ravel()
    _, inverse, counts = np.unique(t, return_inverse=True, return_counts=True)
    ends = np.cumsum(counts)
    return ((ends - counts + ends) / (2.0 * t.size))[inverse.ravel()]


def measure_overlap(thresholds, grid: int = OVERLAP_GRID, source: dict | None = None) -> InkOverlap:
    """The :class:`InkOverlap` of four plates' threshold arrays (C, M, Y, K; same shape, a pixel
    inks where the coverage exceeds its threshold), counted exactly at ``grid`` nodes per axis."""
    if len(thresholds) != 4:
        raise ValueError(f"measure_overlap: expected 4 threshold arrays (C, M, Y, K), got {len(thresholds)}")
    arrs = [np.asarray(t, dtype=np.float64) for t in thresholds]
    if any(a.shape != arrs[0].shape for a in arrs) or arrs[0].size == 0:
        raise ValueError("measure_overlap: the four threshold arrays must be non-empty and of one shape")
    if not all(np.all(np.isfinite(a)) for a in arrs):
        raise ValueError("measure_overlap: thresholds must be finite")
    if isinstance(grid, bool) or not isinstance(grid, (int, np.integer)) or not 2 <= grid <= 65:
        raise ValueError(f"measure_overlap: grid must be an integer in [2, 65], got {grid!r}")
    G = int(grid)
    nodes = np.linspace(0.0, 1.0, G)
    # a pixel inks at node k exactly when its mid-rank is below the node: k >= b
    b = [np.searchsorted(nodes, _midranks(a), side="right") for a in arrs]
    idx = ((b[0] * (G + 1) + b[1]) * (G + 1) + b[2]) * (G + 1) + b[3]
    H = np.bincount(idx, minlength=(G + 1) ** 4).reshape((G + 1,) * 4)
    F = H.cumsum(0).cumsum(1).cumsum(2).cumsum(3)[:G, :G, :G, :G] / float(idx.size)
    marg = [F[:, -1, -1, -1], F[-1, :, -1, -1], F[-1, -1, :, -1], F[-1, -1, -1, :]]
    table = np.ascontiguousarray(F - np.einsum("i,j,k,l->ijkl", *marg))
    table.setflags(write=False)
    digest = hashlib.sha256(table.tobytes()).hexdigest()[:20]
    return InkOverlap(table, dict(source or {}, sample_px=list(arrs[0].shape)), digest)


@functools.lru_cache(maxsize=16)
def _screen_overlap(dpi, lpi, angles, spots, size, grid):
    from .tone import patch_thresholds

    th = [patch_thresholds(dpi, lpi, angles[j], spots[j], size) for j in range(4)]
    return measure_overlap(th, grid, {"dpi": dpi, "lpi": lpi, "angles": list(angles),
                                      "spot": list(spots)})


def screen_overlap(dpi, lpi, angles=(15.0, 75.0, 0.0, 45.0), spot="round", *, size=None,
                   grid: int = OVERLAP_GRID) -> InkOverlap:
    """The :class:`InkOverlap` of the pipeline's AM screens (:func:`halftone.screen_cmyk` at the
    global origin, thresholds by :func:`halftone.press.tone.pixel_thresholds` on a ``size``-pixel
    square patch, the tone curves' default), memoised per parameters."""
    from .tone import plate_angles_spots

    angles, spots = plate_angles_spots(angles, spot)
    return _screen_overlap(float(dpi), float(lpi), angles, spots, size, grid)


@functools.lru_cache(maxsize=8)
def fm_overlap(size: int = 64, seed: int = 0, grid: int = OVERLAP_GRID) -> InkOverlap:
    """The :class:`InkOverlap` of the blue-noise FM plates (:func:`halftone.screen_cmyk_fm`: one
    mask tile of each plate is the whole period). Their four views of one mask overlap close to
    Demichel's products but not exactly (departure up to 0.014 of the area; measured over 20 random
    four-ink patches: Demichel mean 0.32, max 0.77 CIEDE2000; this model mean 0.12, max 0.46)."""
    from ..fm import plate_thresholds

    return measure_overlap([plate_thresholds(k, size, seed) for k in range(4)], grid,
                           {"screening": "fm", "mask_size": int(size), "seed": int(seed)})


def check_overlap_name(name) -> str:
    """The canonical overlap model name (:data:`OVERLAP_MODELS`)."""
    return check_choice(name, OVERLAP_MODELS, "overlap")


def overlap_model(name, screening="am", dpi=600.0, lpi=100.0, angles=(15.0, 75.0, 0.0, 45.0),
                  spot="round") -> InkOverlap:
    """The pipeline's choice: ``name="screen"`` measures the plates' overlap where their thresholds
    are known (``screening="am"``: :func:`screen_overlap` of these screens; ``"fm"``:
    :func:`fm_overlap`) and falls back to :data:`DEMICHEL` for screenings without thresholds (error
    diffusion, named dither methods); ``name="demichel"``: :data:`DEMICHEL` always."""
    key = check_overlap_name(name)
    if key == "demichel":
        return DEMICHEL
    if screening == "am":
        return screen_overlap(dpi, lpi, angles, spot)
    if screening == "fm":
        return fm_overlap()
    return DEMICHEL


def moebius(root) -> np.ndarray:
    """``r_T = sum_{S subset of T} (-1)^{|T| - |S|} root_S`` for the 16 primaries' rows (bits C=8, M=4,
    Y=2, K=1), so that ``sum_S area_S root_S = sum_T joint_T r_T``."""
    root = np.asarray(root, dtype=np.float64)
    out = np.zeros_like(root)
    for T in range(16):
        for S in range(16):
            if S & T == S:
                out[T] += (-1) ** (bin(T).count("1") - bin(S).count("1")) * root[S]
    return np.ascontiguousarray(out)


def check_overlap(overlap) -> InkOverlap:
    """``overlap`` itself, :data:`DEMICHEL` for None; a ``TypeError`` for anything else."""
    if overlap is None:
        return DEMICHEL
    if not isinstance(overlap, InkOverlap):
        raise TypeError(f"overlap: expected a halftone.press.overlap.InkOverlap or None, got {type(overlap).__name__}")
    return overlap


def overlap_args(overlap, root):
    """``(table, r)`` for the kernels: the overlap's table (or a 1-node one for Demichel) and the
    Moebius transform of ``root``."""
    return np.ascontiguousarray(check_overlap(overlap).table), moebius(root)


@njit(cache=True, nogil=True)
def add_departure(x, table, r, S, dS, jac):  # pragma: no cover - compiled
    """Add ``sum_T D_T(x) r_T`` to ``S`` (3,) and, when ``jac``, its derivative to ``dS`` (3, 4)."""
    G = table.shape[0]
    if G < 2:
        return
    g1 = G - 1
    i0 = np.empty(4, np.int64)
    f = np.empty(4)
    for j in range(4):
        p = min(max(x[j], 0.0), 1.0) * g1
        i = min(int(p), G - 2)
        i0[j] = i
        f[j] = p - i
    ii = np.empty(4, np.int64)
    ff = np.empty(4)
    lo = np.empty(4, np.int64)
    grad = np.empty(4)
    w = np.empty(4)
    sg = np.empty(4)
    at = np.empty(4, np.int64)
    for T in range(3, 16):
        if (T >> 3) + ((T >> 2) & 1) + ((T >> 1) & 1) + (T & 1) < 2:
            continue
        for j in range(4):
            if (T >> (3 - j)) & 1:
                ii[j] = i0[j]
                ff[j] = f[j]
                lo[j] = 0
            else:  # an ink outside T at coverage 1: the last node, weight 1
                ii[j] = G - 2
                ff[j] = 1.0
                lo[j] = 1
        val = 0.0
        grad[:] = 0.0
        for corner in range(16):  # the cell's corners (bits C, M, Y, K), those of weight 0 skipped
            skip = False
            for j in range(4):
                b = (corner >> (3 - j)) & 1
                skip |= b < lo[j]
                w[j] = ff[j] if b else 1.0 - ff[j]
                sg[j] = 1.0 if b else -1.0
                at[j] = ii[j] + b
            if skip:
                continue
            d = table[at[0], at[1], at[2], at[3]]
            val += w[0] * w[1] * w[2] * w[3] * d
            if jac:
                for j in range(4):
                    o = sg[j] * d
                    for q in range(4):
                        if q != j:
                            o *= w[q]
                    grad[j] += o
        for e in range(3):
            S[e] += val * r[T, e]
        if jac:
            for j in range(4):
                if (T >> (3 - j)) & 1:
                    for e in range(3):
                        dS[e, j] += grad[j] * g1 * r[T, e]
