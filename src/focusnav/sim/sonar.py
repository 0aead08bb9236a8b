"""A sonar ring baseline: the Nomad 150's 16 ultrasonic transducers, ray cast.

The paper's robot had a ring of sonars that the authors switched off; this model is the
comparison the paper argues against. Each transducer is a cone (``beam_deg`` full width,
25 degrees for the Polaroid 6500 the Nomad carried) sampled by a small fan of rays cast
against the scene's primitives. A ray returns an echo only when it meets a surface at an
angle of incidence (between the ray and the surface normal) no larger than
``critical_deg``; beyond it the pulse reflects away specularly and is lost. A transducer
reads the nearest echo of its cone, with Gaussian range noise of ``noise`` (relative), or
``max_range_m`` when the whole cone is lost or nothing lies within range.

Because the ring is a single horizontal fan at ``height_m``, a dropoff, a low kerb below
the cone or a table top above it produce no echo at all: the floor itself is hit at a
grazing angle and never answers. That is the physics behind the paper's argument, and the
comparison in ``focusnav sim --sensor sonar`` shows it (the robot falls) rather than
asserting it.

The module also holds the small vectorised ray caster (:func:`cast_rays`) shared by the
geometric baselines (sonar and the ``ideal`` depth sensor); the camera renderer has its
own.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, InputError
from focusnav.sim.primitives import Box, Cylinder, Primitive, Scene

__all__ = ["RayHits", "SonarReading", "SonarRing", "cast_rays"]

_EPS = 1e-9


@dataclass(frozen=True)
class RayHits:
    """First intersections of a batch of rays.

    Attributes
    ----------
    t : (N,) ndarray, m
        Distance along each (unit) ray to its first hit; ``inf`` where nothing was hit
        within range.
    normal : (N, 3) ndarray
        Outward unit surface normal at the hit (zeros where nothing was hit).
    index : (N,) ndarray of int
        Index of the primitive hit (into the sequence given), -1 where nothing was hit.
    """

    t: NDArray[np.float64]
    normal: NDArray[np.float64]
    index: NDArray[np.intp]


def _check_rays(origins: NDArray[np.float64], directions: NDArray[np.float64]) -> None:
    if origins.ndim != 2 or origins.shape[1] != 3:
        raise InputError(f"origins: expected an (N, 3) array, got shape {origins.shape}")
    if directions.shape != origins.shape:
        raise InputError(
            f"directions: expected shape {origins.shape} (same as origins), got {directions.shape}"
        )
    if not (np.isfinite(origins).all() and np.isfinite(directions).all()):
        raise InputError("origins/directions: expected finite values, got NaN or Inf")


def _cast_boxes(
    boxes: Sequence[Box], o: NDArray[np.float64], d: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    """Slab test of N rays against P yaw-rotated boxes; nearest hit per ray."""
    n = o.shape[0]
    cx = np.array([b.x for b in boxes])
    cy = np.array([b.y for b in boxes])
    cz = np.array([(b.z0 + b.z1) / 2 for b in boxes])
    hx = np.array([b.lx / 2 for b in boxes])
    hy = np.array([b.ly / 2 for b in boxes])
    hz = np.array([(b.z1 - b.z0) / 2 for b in boxes])
    c = np.cos(np.array([b.yaw for b in boxes]))
    s = np.sin(np.array([b.yaw for b in boxes]))
    # Ray in each box's frame: (N, P).
    dx0 = o[:, 0:1] - cx
    dy0 = o[:, 1:2] - cy
    ou = c * dx0 + s * dy0
    ov = -s * dx0 + c * dy0
    ow = o[:, 2:3] - cz
    du = c * d[:, 0:1] + s * d[:, 1:2]
    dv = -s * d[:, 0:1] + c * d[:, 1:2]
    dw = np.broadcast_to(d[:, 2:3], du.shape)
    tmin = np.full(du.shape, -np.inf)
    tmax = np.full(du.shape, np.inf)
    axis = np.zeros(du.shape, dtype=np.int8)
    for k, (ok, dk, hk) in enumerate(((ou, du, hx), (ov, dv, hy), (ow, dw, hz))):
        dk_safe = np.where(np.abs(dk) < 1e-12, 1e-12, dk)
        t1 = (-hk - ok) / dk_safe
        t2 = (hk - ok) / dk_safe
        lo = np.minimum(t1, t2)
        hi = np.maximum(t1, t2)
        better = lo > tmin
        axis = np.where(better, k, axis).astype(np.int8)
        tmin = np.where(better, lo, tmin)
        tmax = np.minimum(tmax, hi)
    # Rays starting inside a box do not see it (the caster is for sensors outside solids).
    hit = (tmax >= tmin) & (tmin > _EPS)
    t = np.where(hit, tmin, np.inf)
    j = np.argmin(t, axis=1) if t.shape[1] else np.zeros(n, dtype=np.intp)
    rows = np.arange(n)
    tb = t[rows, j]
    ax = axis[rows, j]
    sign_u = -np.sign(du[rows, j])
    sign_v = -np.sign(dv[rows, j])
    sign_w = -np.sign(dw[rows, j])
    cj, sj = c[j], s[j]
    normal = np.zeros((n, 3))
    # Local axis normal rotated back to the world by the box's yaw.
    nu = np.where(ax == 0, sign_u, 0.0)
    nv = np.where(ax == 1, sign_v, 0.0)
    normal[:, 0] = cj * nu - sj * nv
    normal[:, 1] = sj * nu + cj * nv
    normal[:, 2] = np.where(ax == 2, sign_w, 0.0)
    return tb, normal, j.astype(np.intp)


def _cast_cylinders(
    cyls: Sequence[Cylinder], o: NDArray[np.float64], d: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    """N rays against P vertical capped cylinders; nearest hit per ray."""
    n = o.shape[0]
    cx = np.array([q.x for q in cyls])
    cy = np.array([q.y for q in cyls])
    r = np.array([q.radius for q in cyls])
    z0 = np.array([q.z0 for q in cyls])
    z1 = np.array([q.z1 for q in cyls])
    px = o[:, 0:1] - cx
    py = o[:, 1:2] - cy
    dx, dy, dz = d[:, 0:1], d[:, 1:2], d[:, 2:3]
    a = dx * dx + dy * dy
    b = 2.0 * (px * dx + py * dy)
    cc = px * px + py * py - r * r
    disc = b * b - 4.0 * a * cc
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-b - np.sqrt(np.where(disc >= 0, disc, np.nan))) / (2.0 * a)
    z_side = o[:, 2:3] + t_side * dz
    side_ok = (disc >= 0) & (a > 1e-18) & (t_side > _EPS) & (z_side >= z0) & (z_side <= z1)
    t_side = np.where(side_ok, t_side, np.inf)
    # Caps: the top seen from above, the bottom from below.
    dz_safe = np.where(np.abs(dz) < 1e-12, 1e-12, dz)
    zc = np.where(dz < 0, z1, z0)
    t_cap = (zc - o[:, 2:3]) / dz_safe
    qx = px + t_cap * dx
    qy = py + t_cap * dy
    cap_ok = (np.abs(dz) >= 1e-12) & (t_cap > _EPS) & (qx * qx + qy * qy <= r * r)
    t_cap = np.where(cap_ok, t_cap, np.inf)
    t = np.minimum(t_side, t_cap)
    j = np.argmin(t, axis=1)
    rows = np.arange(n)
    tb = t[rows, j]
    is_cap = t_cap[rows, j] <= t_side[rows, j]
    normal = np.zeros((n, 3))
    tf = np.where(np.isfinite(tb), tb, 0.0)
    hx = px[rows, j] + tf * dx[:, 0]
    hy = py[rows, j] + tf * dy[:, 0]
    with np.errstate(invalid="ignore"):
        normal[:, 0] = np.where(is_cap, 0.0, hx / r[j])
        normal[:, 1] = np.where(is_cap, 0.0, hy / r[j])
    normal[:, 2] = np.where(is_cap, -np.sign(dz[:, 0]), 0.0)
    normal[~np.isfinite(tb)] = 0.0
    return tb, normal, j.astype(np.intp)


def cast_rays(
    primitives: Sequence[Primitive],
    origins: NDArray[np.float64],
    directions: NDArray[np.float64],
    *,
    max_range_m: float = math.inf,
) -> RayHits:
    """Cast rays against boxes (with yaw) and vertical cylinders; first hit per ray.

    Parameters
    ----------
    primitives : sequence of Box or Cylinder
        World-frame solids (floors included: a floor is a box whose top is walkable).
    origins : (N, 3) ndarray, m
        Ray origins. A ray starting inside a solid does not see that solid.
    directions : (N, 3) ndarray
        Ray directions; normalised here.
    max_range_m : float, m
        Hits farther than this are reported as misses.

    Returns
    -------
    RayHits
        Distance, outward normal and primitive index of each ray's first hit.

    Examples
    --------
    >>> from focusnav.sim.primitives import Box
    >>> wall = Box(x=2.0, y=0.0, lx=0.1, ly=4.0, z0=0.0, z1=2.0)
    >>> hits = cast_rays([wall], np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    >>> round(float(hits.t[0]), 6), hits.normal[0].tolist()
    (1.95, [-1.0, 0.0, 0.0])
    """
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    _check_rays(o, d)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    if (norm <= 0).any():
        raise InputError("directions: expected non-zero vectors, got a zero vector")
    d = d / norm
    n = o.shape[0]
    best_t = np.full(n, np.inf)
    best_n = np.zeros((n, 3))
    best_i = np.full(n, -1, dtype=np.intp)
    box_idx = [i for i, p in enumerate(primitives) if isinstance(p, Box)]
    cyl_idx = [i for i, p in enumerate(primitives) if isinstance(p, Cylinder)]
    if len(box_idx) + len(cyl_idx) != len(primitives):
        bad = next(p for p in primitives if not isinstance(p, Box | Cylinder))
        raise InputError(f"primitives: expected Box or Cylinder, got {type(bad).__name__}")
    for idx in (box_idx, cyl_idx):
        if not idx or n == 0:
            continue
        if idx is box_idx:
            t, nrm, j = _cast_boxes([primitives[i] for i in idx], o, d)  # type: ignore[misc]
        else:
            t, nrm, j = _cast_cylinders([primitives[i] for i in idx], o, d)  # type: ignore[misc]
        closer = t < best_t
        best_t = np.where(closer, t, best_t)
        best_n[closer] = nrm[closer]
        best_i = np.where(closer, np.asarray(idx, dtype=np.intp)[j], best_i)
    miss = best_t > max_range_m
    best_t[miss] = np.inf
    best_n[miss] = 0.0
    best_i[miss] = -1
    return RayHits(t=best_t, normal=best_n, index=best_i)


@dataclass(frozen=True)
class SonarReading:
    """One sweep of the ring.

    Attributes
    ----------
    ranges_m : (n,) ndarray, m
        Reading of each transducer, measured from its face on the robot's perimeter;
        ``max_range_m`` where no echo came back.
    echo : (n,) ndarray of bool
        Whether the transducer received an echo (False: nothing in range, or every ray of
        its cone reflected away specularly).
    azimuth_rad : (n,) ndarray, rad
        Direction of each transducer in the robot frame (0 = forward, CCW positive).
    """

    ranges_m: NDArray[np.float64]
    echo: NDArray[np.bool_]
    azimuth_rad: NDArray[np.float64]


@dataclass(frozen=True)
class SonarRing:
    """The Nomad 150's sonar ring.

    Parameters
    ----------
    n : int
        Number of transducers, evenly spaced; transducer 0 faces forward, then CCW.
    beam_deg : float, degrees
        Full width of each transducer's cone.
    min_range_m, max_range_m : float, m
        Closer echoes read ``min_range_m`` (the Polaroid's blanking interval: the reading
        saturates; we keep it conservative rather than dropping it); nothing beyond
        ``max_range_m`` is heard.
    height_m : float, m
        Height of the ring above the floor the robot stands on.
    radius_m : float, m
        Radius at which the transducers sit (the robot's: 0.4826 m diameter).
    critical_deg : float, degrees
        Largest angle of incidence that still returns an echo.
    noise : float
        Standard deviation of the range noise, relative to the range (0.01 = 1 %).
    rays_azimuth, rays_elevation : int
        Rays sampled across the cone (a square fan clipped to the circular cone).
    """

    n: int = 16
    beam_deg: float = 25.0
    min_range_m: float = 0.15
    max_range_m: float = 10.0
    height_m: float = 0.4
    radius_m: float = 0.4826 / 2
    critical_deg: float = 22.5
    noise: float = 0.01
    rays_azimuth: int = 9
    rays_elevation: int = 5

    def __post_init__(self) -> None:
        if not isinstance(self.n, int) or self.n < 1:
            raise ConfigError(f"SonarRing.n: expected a positive integer, got {self.n!r}")
        for name in ("beam_deg", "max_range_m", "height_m", "critical_deg"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"SonarRing.{name}: expected a positive number, got {v!r}")
        for name in ("min_range_m", "radius_m", "noise"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"SonarRing.{name}: expected a number >= 0, got {v!r}")
        if self.min_range_m >= self.max_range_m:
            raise ConfigError(
                f"SonarRing.min_range_m: expected less than max_range_m "
                f"({self.max_range_m}), got {self.min_range_m!r}"
            )
        for name in ("rays_azimuth", "rays_elevation"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"SonarRing.{name}: expected a positive integer, got {v!r}")

    @property
    def azimuth_rad(self) -> NDArray[np.float64]:
        """Direction of each transducer in the robot frame, (n,) rad."""
        return np.arange(self.n, dtype=np.float64) * (2.0 * math.pi / self.n)

    def _cone(self) -> NDArray[np.float64]:
        """(K, 2) (azimuth, elevation) offsets of the rays inside one cone, rad."""
        half = math.radians(self.beam_deg) / 2
        az = np.linspace(-half, half, self.rays_azimuth) if self.rays_azimuth > 1 else [0.0]
        el = np.linspace(-half, half, self.rays_elevation) if self.rays_elevation > 1 else [0.0]
        a, e = np.meshgrid(np.asarray(az), np.asarray(el))
        keep = a * a + e * e <= half * half + 1e-12
        return np.stack([a[keep], e[keep]], axis=1)

    def rays(
        self, pose: tuple[float, float, float], *, base_z: float = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
        """World-frame rays of every transducer's cone.

        Returns
        -------
        origins, directions : (n*K, 3) ndarray
        owner : (n*K,) ndarray of int
            Transducer index of each ray.
        """
        x, y, yaw = (float(v) for v in pose)
        cone = self._cone()
        k = cone.shape[0]
        az0 = yaw + self.azimuth_rad
        owner = np.repeat(np.arange(self.n), k)
        az = np.repeat(az0, k) + np.tile(cone[:, 0], self.n)
        el = np.tile(cone[:, 1], self.n)
        dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
        ox = x + self.radius_m * np.cos(np.repeat(az0, k))
        oy = y + self.radius_m * np.sin(np.repeat(az0, k))
        oz = np.full(ox.shape, base_z + self.height_m)
        return np.stack([ox, oy, oz], axis=1), dirs, owner

    def read(
        self,
        scene: Scene,
        pose: tuple[float, float, float],
        *,
        rng: np.random.Generator,
        base_z: float = 0.0,
    ) -> SonarReading:
        """Fire every transducer once.

        Parameters
        ----------
        scene : Scene
        pose : (x, y, yaw)
            Robot pose, m and rad (REP-103).
        rng : numpy.random.Generator
            Source of the range noise.
        base_z : float, m
            Height of the floor under the robot.

        Returns
        -------
        SonarReading
        """
        if not isinstance(rng, np.random.Generator):
            raise InputError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
        if len(pose) != 3 or not all(math.isfinite(float(v)) for v in pose):
            raise InputError(f"pose: expected finite (x, y, yaw), got {pose!r}")
        origins, dirs, owner = self.rays(pose, base_z=base_z)
        # Only primitives that could be within range matter.
        x, y = float(pose[0]), float(pose[1])
        reach = self.max_range_m + self.radius_m
        prims = [p for p in scene.primitives if p.distance_xy(x, y) <= reach]
        hits = cast_rays(prims, origins, dirs, max_range_m=self.max_range_m)
        cos_inc = -np.einsum("ij,ij->i", dirs, hits.normal)
        valid = np.isfinite(hits.t) & (cos_inc >= math.cos(math.radians(self.critical_deg)))
        t = np.where(valid, hits.t, np.inf)
        nearest = np.full(self.n, np.inf)
        np.minimum.at(nearest, owner, t)
        echo = np.isfinite(nearest)
        noisy = nearest * (1.0 + self.noise * rng.standard_normal(self.n))
        ranges = np.where(
            echo, np.clip(noisy, self.min_range_m, self.max_range_m), self.max_range_m
        )
        return SonarReading(ranges_m=ranges, echo=echo, azimuth_rad=self.azimuth_rad)
