"""Reference renderer: thin-lens, aperture-sampled ray tracing with exact occlusion.

Every pixel integrates the radiance of ``samples`` rays from points spread over the lens
aperture (a golden-angle spiral: deterministic and evenly spread, so the estimate
converges much faster than random sampling) through the pixel's in-focus point on the
plane at the focus distance. Occlusion is whatever the rays hit: no layers, no fill. The
surface radiance is the same footprint-filtered function the fast renderer samples, so the
comparison isolates the defocus approximation. Then the same base Gaussian.

Slow (pure NumPy, ``samples`` rays per pixel): meant for small crops in tests and the
benchmark's error figure.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError
from focusnav.rig import Rig
from focusnav.sim.primitives import Scene
from focusnav.sim.render import _raycast
from focusnav.sim.render._camera import Camera, cameras, pack_scene

__all__ = ["aperture_samples", "reference_render"]

_GOLDEN = math.pi * (3.0 - math.sqrt(5.0))


def aperture_samples(n: int) -> NDArray[np.float64]:
    """``n`` points evenly spread over the unit disc (Vogel's golden-angle spiral), ``(n, 2)``."""
    k = np.arange(n) + 0.5
    r = np.sqrt(k / n)
    phi = k * _GOLDEN
    return np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)


def reference_render(
    rig: Rig,
    scene: Scene,
    pose: tuple[float, float, float],
    *,
    camera: int,
    rows: tuple[int, int],
    cols: tuple[int, int],
    base_z: float = 0.0,
    samples: int = 512,
    base_sigma_px: float = 0.5,
    focus_m: float | None = None,
) -> NDArray[np.float32]:
    """Defocused radiance of a crop of one camera, by aperture-sampled ray tracing.

    Parameters
    ----------
    rig : Rig
    scene : Scene
    pose : (x, y, yaw)
        Robot pose (m, m, rad), as for :meth:`Renderer.render`.
    camera : int
        Camera index (0 = nearest focus).
    rows, cols : (start, stop)
        Half-open pixel ranges of the crop.
    base_z : float, m
    samples : int
        Aperture rays per pixel.
    base_sigma_px : float, px
        Final Gaussian, as in the fast renderer (applied with the crop's own 3-sigma
        margin, so it is exact inside the crop).
    focus_m : float, optional
        Focus distance replacing the rig's for this camera.

    Returns
    -------
    image : (rows, cols) ndarray of float32
        Defocused radiance, comparable to :attr:`RenderResult.blurred`.
    """
    if not (isinstance(camera, int) and 0 <= camera < rig.n_cameras):
        raise ConfigError(f"camera: expected an index in [0, {rig.n_cameras}), got {camera!r}")
    if not (isinstance(samples, int) and samples >= 1):
        raise ConfigError(f"samples: expected an integer >= 1, got {samples!r}")
    r0, r1 = (int(v) for v in rows)
    c0, c1 = (int(v) for v in cols)
    if not (0 <= r0 < r1 <= rig.height_px and 0 <= c0 < c1 <= rig.width_px):
        raise ConfigError(
            f"rows, cols: expected ranges inside the {rig.height_px} x {rig.width_px} image, "
            f"got rows={rows!r}, cols={cols!r}"
        )
    s = rig.focus_m[camera] if focus_m is None else float(focus_m)
    f = rig.focal_length_m
    base = cameras(rig, pose, base_z=base_z)[camera]
    cam = Camera(
        base.centre,
        base.forward,
        base.right,
        base.down,
        f * s / (s - f) / rig.pixel_pitch_m,
        base.cx,
        base.cy,
        base.width,
        base.height,
    )
    packed = pack_scene(scene)
    m = math.ceil(3 * base_sigma_px) if base_sigma_px > 0 else 0
    R0, R1, C0, C1 = r0 - m, r1 + m, c0 - m, c1 + m
    rr, cc = np.mgrid[R0:R1, C0:C1].astype(np.float64)
    chief = cam.directions(rr, cc).reshape(-1, 3)
    focus_pts = cam.centre + s * chief
    ap = aperture_samples(samples) * (f / rig.f_number / 2.0)
    up = -cam.down
    du, dv = cam.right / cam.focal_px, cam.down / cam.focal_px
    acc = np.zeros(chief.shape[0])
    # chunk the aperture so the ray arrays stay small
    chunk = max(1, 200_000 // chief.shape[0])
    for a0 in range(0, samples, chunk):
        a = ap[a0 : a0 + chunk]
        origins = cam.centre + a[:, 0, None] * cam.right + a[:, 1, None] * up  # (k, 3)
        o = np.repeat(origins[:, None, :], chief.shape[0], axis=1).reshape(-1, 3)
        d = (np.tile(focus_pts, (a.shape[0], 1)) - o) / s  # forward component 1
        t, prim, face = _raycast.cast(o, d, packed)
        rad = _raycast.radiance_at(o, d, t, prim, face, packed, du, dv)
        acc += rad.reshape(a.shape[0], -1).sum(axis=0)
    img = (acc / samples).reshape(R1 - R0, C1 - C0).astype(np.float32)
    if base_sigma_px > 0:
        img = np.asarray(cv2.GaussianBlur(img, (0, 0), base_sigma_px), dtype=np.float32)
    return img[m : m + (r1 - r0), m : m + (c1 - c0)]
