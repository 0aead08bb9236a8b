"""A small synthetic focal stack with known depths, for trying the package with no data.

A broadband texture is placed at a chosen depth per grid cell and blurred, per camera, by
the thin-lens blur disc of the rig (an anti-aliased pillbox, as DESIGN §5 prescribes),
then given sensor noise and quantised to 8 bits. The true label of a cell is the camera
whose focus gives the smallest blur disc at the cell's depth.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from focusnav.perception._measures import region_edges
from focusnav.rig import Rig

__all__ = ["example_depths", "example_stack", "pillbox"]


def example_depths(grid: tuple[int, int] = (5, 8)) -> NDArray[np.float64]:
    """Depth (m) per cell of the bundled example: far wall, medium floor, a close box.

    Top ``rows - 2`` rows at 3 m (far), bottom two rows at 0.8 m (medium) except a close
    obstacle at 0.45 m in the left-centre columns of the bottom two rows.
    """
    rows, cols = grid
    d = np.full(grid, 3.0)
    d[max(rows - 2, 0) :] = 0.8
    c0 = cols // 4
    d[max(rows - 2, 0) :, c0 : c0 + max(cols // 4, 1)] = 0.45
    return d


@lru_cache(maxsize=64)
def _pillbox_cached(diameter: float) -> NDArray[np.float64]:
    r = diameter / 2.0
    if r <= 0.5:
        k = np.zeros((1, 1))
        k[0, 0] = 1.0
        return k
    half = int(np.ceil(r))
    sub = 8  # supersampling per pixel side for the anti-aliased edge
    ax = (np.arange((2 * half + 1) * sub) + 0.5) / sub - (half + 0.5)
    yy, xx = np.meshgrid(ax, ax, indexing="ij")
    inside = (xx * xx + yy * yy <= r * r).astype(np.float64)
    k = inside.reshape(2 * half + 1, sub, 2 * half + 1, sub).mean(axis=(1, 3))
    k /= k.sum()
    k.flags.writeable = False
    return k


def pillbox(diameter_px: float) -> NDArray[np.float64]:
    """Anti-aliased disc kernel of the given diameter (px), summing to 1.

    Diameters up to 1 px give the identity kernel.
    """
    return _pillbox_cached(round(float(diameter_px), 3))


def _texture(shape: tuple[int, int], rng: np.random.Generator) -> NDArray[np.float64]:
    """Broadband texture (white noise plus a little 1/f structure), DN in about 40..215."""
    h, w = shape
    white = rng.standard_normal(shape)
    spec = np.fft.rfft2(rng.standard_normal(shape))
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    pink = np.fft.irfft2(spec / f, s=shape)
    pink /= pink.std()
    t = 0.7 * white + 0.5 * pink
    return np.asarray(127.5 + 30.0 * t, dtype=np.float64)


def example_stack(
    *,
    depths_m: NDArray[np.float64] | None = None,
    shape: tuple[int, int] = (240, 320),
    rig: Rig | None = None,
    gains: tuple[float, ...] | None = None,
    brightness: float = 1.0,
    noise_sigma: float = 0.8,
    seed: int = 0,
) -> tuple[NDArray[np.uint8], NDArray[np.int8]]:
    """Render a synthetic focal stack with known depth per grid cell.

    Parameters
    ----------
    depths_m : (rows, cols) ndarray, m, optional
        Depth of each cell's textured plane; default :func:`example_depths` for a 5 x 8 grid.
    shape : (H, W), default (240, 320)
        Image size in pixels. The rig's blur (computed for its own resolution) is scaled
        to this width.
    rig : Rig, optional
        Optics; default the paper's rig (f/1.4, focus 0.4, 1, 2 m).
    gains : tuple of float, optional
        Per-camera gain applied before noise and quantisation (default all 1).
    brightness : float, default 1.0
        Scene radiance scale (illumination), the same for every camera.
    noise_sigma : float, DN, default 0.8
        Gaussian read noise.
    seed : int
        Seed of the texture and noise (``numpy.random.default_rng(seed)``).

    Returns
    -------
    images : (n, H, W) ndarray of uint8
        Nearest focus first.
    truth : (rows, cols) ndarray of int8
        Label of the camera with the smallest blur disc per cell (n - 1 = nearest).
    """
    import cv2

    rig = Rig() if rig is None else rig
    depths = example_depths() if depths_m is None else np.asarray(depths_m, dtype=np.float64)
    n = rig.n_cameras
    gains = (1.0,) * n if gains is None else tuple(gains)
    rng = np.random.default_rng(seed)
    h, w = shape
    scale = w / rig.width_px
    rows, cols = depths.shape
    re, ce = region_edges(h, rows), region_edges(w, cols)
    tex = brightness * _texture(shape, rng)
    out = np.empty((n, h, w), dtype=np.uint8)
    blur = np.stack([rig.blur_px(depths, k) * scale for k in range(n)])
    truth = (n - 1 - np.argmin(blur, axis=0)).astype(np.int8)
    for k in range(n):
        img = np.empty(shape)
        for d in np.unique(depths):
            kern = pillbox(float(rig.blur_px(d, k)) * scale)
            layer = cv2.filter2D(tex, cv2.CV_64F, kern, borderType=cv2.BORDER_REFLECT)
            layer = cv2.GaussianBlur(layer, (0, 0), 0.5)
            for r in range(rows):
                for c in range(cols):
                    if depths[r, c] == d:
                        sl = (slice(re[r], re[r + 1]), slice(ce[c], ce[c + 1]))
                        img[sl] = layer[sl]
        img = gains[k] * img + rng.normal(0.0, noise_sigma, shape)
        out[k] = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return out, truth
