"""Procedural surface textures with broadband spectra, sampled without aliasing.

Each texture is a periodic tile of reflectance modulation ``m`` (zero mean) synthesised once,
deterministically, from shaped noise in the Fourier domain (so its spectrum is what we ask
for: broadband power laws between physical wavelength limits), plus structure where a
material has it (checkerboard tiles and grout, brick courses, a weave). The tile is stored
with a full mip-map pyramid (2x2 box averages), and every lookup is *prefiltered by the
pixel's footprint on the surface*: trilinear interpolation between the two mip levels that
bracket the footprint's minor axis, with up to four such samples spread along the major
axis (anisotropic filtering, as for a floor seen at a grazing angle). Texture detail finer
than the pixel can resolve is therefore averaged away, never aliased into false sharpness:
an aliased far floor would look sharp in every camera.

A surface's reflectance is ``albedo * max(1 + contrast * m(s / scale, t / scale), 0.02)``
with ``(s, t)`` the surface coordinates in metres (top faces: world ``x, y``; side faces:
along-edge and ``z``; cylinders: arc length and ``z``).

The tiles are a fixed part of the world's appearance (each texture has its own fixed
seed), not random state: the same name gives the same tile in every process.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, did_you_mean

__all__ = ["TEXTURES", "TextureAtlas", "atlas", "texture_names"]

_N = 1024  # tile size in texels (a power of two: the mip chain ends at 1 x 1)


@dataclass(frozen=True)
class _Spec:
    texel_m: float
    description: str
    make: Callable[[np.random.Generator, float], NDArray[np.float64]]
    size: int = _N


def _freqs(n: int, texel_m: float) -> NDArray[np.float64]:
    """Radial spatial frequency (cycles/m) of each FFT bin of an ``n x n`` tile."""
    f = np.fft.fftfreq(n, d=texel_m)
    return np.asarray(np.hypot(f[:, None], f[None, :]), dtype=np.float64)


def _band(
    rng: np.random.Generator,
    n: int,
    texel_m: float,
    lo_m: float,
    hi_m: float,
    beta: float,
    *,
    aniso: tuple[float, float] = (1.0, 1.0),
) -> NDArray[np.float64]:
    """Unit-variance periodic noise with power ``~ f**-beta`` for wavelengths ``lo_m..hi_m``.

    Band edges roll off smoothly (a raised-cosine in log frequency over one octave) so the
    tile has no ringing. ``aniso`` stretches the spectrum along (rows, cols).
    """
    fy = np.fft.fftfreq(n, d=texel_m)[:, None] * aniso[0]
    fx = np.fft.fftfreq(n, d=texel_m)[None, :] * aniso[1]
    f = np.hypot(fy, fx)
    f[0, 0] = 1e-9
    lf = np.log2(f)
    lo, hi = math.log2(1.0 / hi_m), math.log2(1.0 / lo_m)  # frequency limits
    w = np.ones_like(f)
    w = np.where(lf < lo, 0.5 + 0.5 * np.cos(np.pi * np.clip(lo - lf, 0.0, 1.0)), w)
    w = np.where(lf > hi, 0.5 + 0.5 * np.cos(np.pi * np.clip(lf - hi, 0.0, 1.0)), w)
    amp = w * f ** (-beta / 2.0)
    amp[0, 0] = 0.0
    spec = np.fft.fft2(rng.standard_normal((n, n))) * amp
    out = np.real(np.fft.ifft2(spec))
    sd = float(out.std())
    return out / sd if sd > 0 else out


def _coords(n: int, texel_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Texel-centre coordinates (t, s) in metres, as (rows, cols) grids."""
    c = (np.arange(n) + 0.5) * texel_m
    return c[:, None] * np.ones((1, n)), np.ones((n, 1)) * c[None, :]


def _carpet(rng: np.random.Generator, tx: float) -> NDArray[np.float64]:
    pile = _band(rng, _N, tx, 0.0015, 0.025, 0.5)
    mottle = _band(rng, _N, tx, 0.04, 0.5, 2.0)
    return 0.22 * np.tanh(1.2 * pile) / 0.7 + 0.06 * mottle


def _concrete(rng: np.random.Generator, tx: float) -> NDArray[np.float64]:
    body = _band(rng, _N, tx, 0.002, 0.5, 1.8)
    grit = _band(rng, _N, tx, 0.001, 0.006, 0.0)
    pores = _band(rng, _N, tx, 0.0015, 0.004, 0.0)
    return 0.10 * body + 0.06 * grit - 0.35 * (pores > 2.3)


def _asphalt(rng: np.random.Generator, tx: float) -> NDArray[np.float64]:
    stones = _band(rng, _N, tx, 0.003, 0.015, 0.0)
    fines = _band(rng, _N, tx, 0.001, 0.003, 0.0)
    patch = _band(rng, _N, tx, 0.1, 1.0, 2.0)
    return 0.18 * np.tanh(1.5 * stones) + 0.05 * fines + 0.05 * patch


_TILE_M = 0.3048  # 12-inch tiles


def _tiles(rng: np.random.Generator, tx: float) -> NDArray[np.float64]:
    t, s = _coords(_N, tx)
    it, is_ = np.floor(t / _TILE_M).astype(int), np.floor(s / _TILE_M).astype(int)
    checker = np.where((it + is_) % 2 == 0, 0.28, -0.28)
    # per-tile shade variation, then fine surface noise
    shade = rng.normal(0.0, 0.04, size=(4, 4))[it % 4, is_ % 4]
    fine = _band(rng, _N, tx, 0.0015, 0.05, 0.8)
    # grout: 6 mm dark lines, edges smoothed over one texel (box-filtered line)
    dt = np.abs((t + _TILE_M / 2) % _TILE_M - _TILE_M / 2)
    ds = np.abs((s + _TILE_M / 2) % _TILE_M - _TILE_M / 2)
    half = 0.003
    cover = np.maximum(
        np.clip((half - dt) / tx + 0.5, 0.0, 1.0), np.clip((half - ds) / tx + 0.5, 0.0, 1.0)
    )
    body = checker + shade + 0.05 * fine
    return np.asarray((1 - cover) * body + cover * -0.55, dtype=np.float64)


def _grass(rng: np.random.Generator, tx: float) -> NDArray[np.float64]:
    blades = _band(rng, _N, tx, 0.002, 0.03, 0.6, aniso=(0.5, 1.5))
    clumps = _band(rng, _N, tx, 0.03, 0.4, 1.5)
    return 0.3 * np.tanh(1.6 * blades) + 0.08 * clumps


def _bush(rng: np.random.Generator, tx: float) -> NDArray[np.float64]:
    leaves = _band(rng, _N, tx, 0.01, 0.08, 0.5)
    veins = _band(rng, _N, tx, 0.002, 0.01, 0.0)
    return 0.38 * np.tanh(2.0 * leaves) + 0.12 * veins - 0.25 * (leaves < -1.3)


def _wall_rich(rng: np.random.Generator, tx: float) -> NDArray[np.float64]:
    # painted brick courses (0.2 x 0.065 m bricks, 8 mm mortar) under a speckled finish
    t, s = _coords(_N, tx)
    course = 0.0768  # 1024 * 1.5 mm / 20 courses
    brick = 0.2048  # 1024 * 1.5 mm / 7.5 -> offset every other course
    row = np.floor(t / course)
    sh = s + (row % 2) * brick / 2
    dt = np.abs(t % course - course / 2)
    ds = np.abs(sh % brick - brick / 2)
    mortar = np.maximum(
        np.clip((dt - (course / 2 - 0.004)) / tx + 0.5, 0, 1),
        np.clip((ds - (brick / 2 - 0.004)) / tx + 0.5, 0, 1),
    )
    per_brick = rng.normal(0.0, 0.08, size=(64, 64))[
        row.astype(int) % 64, np.floor(sh / brick).astype(int) % 64
    ]
    speckle = _band(rng, _N, tx, 0.0015, 0.3, 1.0)
    return np.asarray(per_brick + 0.12 * speckle - 0.3 * mortar, dtype=np.float64)


def _wall_plain(rng: np.random.Generator, tx: float) -> NDArray[np.float64]:
    return 0.02 * _band(rng, _N, tx, 0.002, 0.3, 1.5)


def _cloth(rng: np.random.Generator, tx: float) -> NDArray[np.float64]:
    t, s = _coords(_N, tx)
    period = 4 * tx  # 2.4 mm weave, 256 repeats per tile
    weave = np.sin(2 * np.pi * s / period) * np.sin(2 * np.pi * t / period)
    folds = _band(rng, _N, tx, 0.02, 0.3, 2.0)
    fibres = _band(rng, _N, tx, 0.0012, 0.01, 0.3)
    return 0.08 * weave + 0.15 * folds + 0.1 * fibres


def _paint(rng: np.random.Generator, tx: float) -> NDArray[np.float64]:
    return np.zeros((1, 1))


TEXTURES: dict[str, _Spec] = {
    "carpet": _Spec(0.001, "loop-pile carpet: strong broadband pile, faint mottling", _carpet),
    "concrete": _Spec(0.001, "concrete: 1/f body, grit and sparse dark pores", _concrete),
    "asphalt": _Spec(0.001, "asphalt: high-contrast aggregate, fines, patches", _asphalt),
    "tiles": _Spec(
        4 * _TILE_M / _N, "12-inch (0.3048 m) checkerboard tiles with 6 mm grout", _tiles
    ),
    "grass": _Spec(0.0015, "grass: elongated blades and clumps", _grass),
    "bush": _Spec(0.002, "bush foliage: leaves with dark gaps", _bush),
    "wall_rich": _Spec(0.0015, "painted brick wall: courses, mortar, speckle", _wall_rich),
    "wall_plain": _Spec(0.0015, "plain painted wall: very weak texture", _wall_plain),
    "paint": _Spec(1.0, "flat paint: textureless", _paint, size=1),
    "cloth": _Spec(0.0006, "woven cloth: weave, fibres and folds (people)", _cloth),
}

_SEEDS = {name: 1000 + i for i, name in enumerate(TEXTURES)}


def texture_names() -> list[str]:
    """Names of the available textures."""
    return list(TEXTURES)


def texture_index(name: str) -> int:
    """Index of texture ``name`` in :func:`atlas`; unknown names raise with a did-you-mean."""
    if name not in TEXTURES:
        raise ConfigError(
            f"Material.texture: unknown texture {name!r}{did_you_mean(name, TEXTURES)} "
            f"(known: {', '.join(TEXTURES)})"
        )
    return list(TEXTURES).index(name)


def _mips(tile: NDArray[np.float64]) -> list[NDArray[np.float32]]:
    levels = [tile.astype(np.float32)]
    while levels[-1].shape[0] > 1:
        a = levels[-1]
        levels.append(0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]))
    return levels


@dataclass(frozen=True)
class TextureAtlas:
    """All texture tiles and their mip pyramids packed in one flat array.

    Attributes
    ----------
    data : (M,) ndarray of float32
        Every level of every texture, row-major, concatenated.
    offset : (n_textures, max_levels) ndarray of int64
        Start of each (texture, level) in ``data``.
    size : (n_textures, max_levels) ndarray of int64
        Side of each (square) level in texels (0 beyond a texture's last level).
    n_levels : (n_textures,) ndarray of int64
    texel_m : (n_textures,) ndarray of float64
        Texel size of level 0, metres.
    """

    data: NDArray[np.float32]
    offset: NDArray[np.int64]
    size: NDArray[np.int64]
    n_levels: NDArray[np.int64]
    texel_m: NDArray[np.float64]

    def sample(
        self,
        tex: NDArray[np.integer],
        s: NDArray[np.float64],
        t: NDArray[np.float64],
        fmaj: NDArray[np.float64],
        fmin: NDArray[np.float64],
        ax: NDArray[np.float64],
        ay: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Footprint-filtered texture values.

        Parameters
        ----------
        tex : (K,) ndarray of int
            Texture index per lookup.
        s, t : (K,) ndarray, m
            Texture-space coordinates (material scale already divided out).
        fmaj, fmin : (K,) ndarray, m
            Lengths of the pixel footprint's major and minor axes in texture space.
        ax, ay : (K,) ndarray
            Unit direction of the major axis in ``(s, t)``.

        Returns
        -------
        m : (K,) ndarray of float64
            Reflectance modulation (zero-mean texture value).
        """
        out = np.zeros(s.shape, dtype=np.float64)
        for k in np.unique(tex):
            sel = tex == k
            out[sel] = self._sample_one(
                int(k), s[sel], t[sel], fmaj[sel], fmin[sel], ax[sel], ay[sel]
            )
        return out

    def _sample_one(
        self,
        k: int,
        s: NDArray[np.float64],
        t: NDArray[np.float64],
        fmaj: NDArray[np.float64],
        fmin: NDArray[np.float64],
        ax: NDArray[np.float64],
        ay: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        nl = int(self.n_levels[k])
        if nl == 1:
            return np.full(s.shape, float(self.data[self.offset[k, 0]]))
        tx = float(self.texel_m[k])
        u, v = s / tx, t / tx
        maj, mnr = fmaj / tx, np.maximum(fmin / tx, 1e-6)
        nsamp = np.clip(np.ceil(maj / mnr), 1, _MAX_ANISO).astype(np.int64)
        width = np.maximum(mnr, maj / nsamp)
        lev = np.clip(np.log2(np.maximum(width, 1.0)), 0.0, nl - 1.0)
        out = np.zeros(s.shape, dtype=np.float64)
        for j in range(_MAX_ANISO):
            use = nsamp > j
            if not use.any():
                break
            n_ = nsamp[use].astype(np.float64)
            off = ((j + 0.5) / n_ - 0.5) * maj[use]
            uu = u[use] + off * ax[use]
            vv = v[use] + off * ay[use]
            out[use] += self._trilinear(k, uu, vv, lev[use]) / n_
        return out

    def _trilinear(
        self, k: int, u: NDArray[np.float64], v: NDArray[np.float64], lev: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        l0 = np.floor(lev).astype(np.int64)
        fl = lev - l0
        l1 = np.minimum(l0 + 1, int(self.n_levels[k]) - 1)
        a = self._bilinear(k, u, v, l0)
        b = self._bilinear(k, u, v, l1)
        return a + fl * (b - a)

    def _bilinear(
        self, k: int, u: NDArray[np.float64], v: NDArray[np.float64], lev: NDArray[np.int64]
    ) -> NDArray[np.float64]:
        n = self.size[k][lev]
        scale = np.ldexp(1.0, -lev)  # level-l texel = 2**l level-0 texels
        x = u * scale - 0.5
        y = v * scale - 0.5
        x0 = np.floor(x)
        y0 = np.floor(y)
        fx, fy = x - x0, y - y0
        xi = x0.astype(np.int64) % n
        yi = y0.astype(np.int64) % n
        xj = (xi + 1) % n
        yj = (yi + 1) % n
        base = self.offset[k][lev]
        d = self.data
        v00 = d[base + yi * n + xi]
        v01 = d[base + yi * n + xj]
        v10 = d[base + yj * n + xi]
        v11 = d[base + yj * n + xj]
        top = v00 + fx * (v01 - v00)
        bot = v10 + fx * (v11 - v10)
        return np.asarray(top + fy * (bot - top), dtype=np.float64)


_MAX_ANISO = 4


@lru_cache(maxsize=1)
def atlas() -> TextureAtlas:
    """The texture atlas (built once per process, ~60 MB).

    The textures are made on threads, one per usable core as for the renderer (see
    :func:`focusnav.sim.render.default_threads`): ~3 s on one core here, ~1.6 s on two.
    Each texture has its own seeded generator, so the atlas does not depend on the threads.
    """
    from focusnav.sim.render._renderer import default_threads

    names = list(TEXTURES)

    def make(name: str) -> list[NDArray[np.float32]]:
        spec = TEXTURES[name]
        tile = spec.make(np.random.default_rng(_SEEDS[name]), spec.texel_m)
        return _mips(tile - tile.mean())

    threads = default_threads(len(names))
    if threads > 1:
        with ThreadPoolExecutor(threads, thread_name_prefix="focusnav-textures") as pool:
            all_levels = list(pool.map(make, names))
    else:
        all_levels = [make(name) for name in names]
    max_l = max(len(lv) for lv in all_levels)
    offset = np.zeros((len(names), max_l), dtype=np.int64)
    size = np.zeros((len(names), max_l), dtype=np.int64)
    chunks = []
    pos = 0
    for k, levels in enumerate(all_levels):
        for j, a in enumerate(levels):
            offset[k, j] = pos
            size[k, j] = a.shape[0]
            chunks.append(a.ravel())
            pos += a.size
    return TextureAtlas(
        data=np.ascontiguousarray(np.concatenate(chunks), dtype=np.float32),
        offset=offset,
        size=size,
        n_levels=np.array([len(lv) for lv in all_levels], dtype=np.int64),
        texel_m=np.array([TEXTURES[n].texel_m for n in names], dtype=np.float64),
    )
