"""Ray casting of boxes and vertical cylinders, and surface radiance at the hits (NumPy).

This is the readable implementation; ``_ckernel.c`` computes the same thing for pinhole
cameras in C (the tests check they agree). Rays are ``o + t d``; for camera rays ``d`` has
a forward component of 1, so ``t`` is the axial depth.

Face codes: 0/1 box -x/+x (local), 2/3 box -y/+y (local), 4 bottom, 5 top, 6 cylinder side.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from focusnav.sim.render._camera import Camera, PackedScene
from focusnav.sim.textures import atlas

__all__ = ["cast", "cast_hidden", "cast_pinhole", "radiance_at", "screen_boxes"]

_EPS = 1e-9
_NEAR = 1e-4  # hits closer than this to the ray origin are ignored (camera inside a solid)

F64 = NDArray[np.float64]


def _hit_box(o: F64, d: F64, b: NDArray[np.float64]) -> tuple[F64, NDArray[np.int8]]:
    x, y, hx, hy, z0, z1, c, s = b
    ox, oy = o[..., 0] - x, o[..., 1] - y
    lo = np.stack(np.broadcast_arrays(c * ox + s * oy, -s * ox + c * oy, o[..., 2]), axis=-1)
    ld = np.stack(
        (c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]), axis=-1
    )
    lo_b = np.array([-hx, -hy, z0])
    hi_b = np.array([hx, hy, z1])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(ld) < _EPS, np.where(ld < 0, -_EPS, _EPS), ld)
        t0 = (lo_b - lo) * inv
        t1 = (hi_b - lo) * inv
    tn = np.minimum(t0, t1)
    tf = np.maximum(t0, t1)
    axis = np.argmax(tn, axis=-1)
    tnear = np.take_along_axis(tn, axis[..., None], axis=-1)[..., 0]
    tfar = tf.min(axis=-1)
    hit = (tnear <= tfar) & (tnear > _NEAR)
    dsel = np.take_along_axis(ld, axis[..., None], axis=-1)[..., 0]
    face = (2 * axis + (dsel < 0)).astype(np.int8)  # entering through -side if moving +
    return np.where(hit, tnear, np.inf), face


def _hit_cyl(o: F64, d: F64, cy: NDArray[np.float64]) -> tuple[F64, NDArray[np.int8]]:
    x, y, r, z0, z1 = cy
    ox, oy, oz = o[..., 0] - x, o[..., 1] - y, o[..., 2]
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    cc = ox * ox + oy * oy - r * r
    disc = b * b - a * cc
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
        zs = oz + ts * dz
        side = (disc >= 0) & (a > _EPS) & (ts > _NEAR) & (zs >= z0) & (zs <= z1)
        t_side = np.where(side, ts, np.inf)
        zc = np.where(oz > z1, z1, z0)
        tc = (zc - oz) / np.where(np.abs(dz) < _EPS, _EPS, dz)
        px, py = ox + tc * dx, oy + tc * dy
        cap = ((oz > z1) | (oz < z0)) & (tc > _NEAR) & (px * px + py * py <= r * r)
    t_cap = np.where(cap, tc, np.inf)
    cap_face = np.where(np.broadcast_to(oz > z1, t_cap.shape), 5, 4).astype(np.int8)
    t = np.minimum(t_side, t_cap)
    face = np.where(t_side <= t_cap, np.int8(6), cap_face).astype(np.int8)
    return t, face


def cast(
    o: F64, d: F64, packed: PackedScene, *, prims: NDArray[np.integer] | None = None
) -> tuple[F64, NDArray[np.int32], NDArray[np.int8]]:
    """Nearest hit of each ray.

    Parameters
    ----------
    o : (3,) or (K, 3) ndarray, m
        Ray origins.
    d : (K, 3) ndarray
        Ray directions (any length; ``t`` is in units of ``|d|``).
    packed : PackedScene
    prims : ndarray of int, optional
        Only these primitives (default all).

    Returns
    -------
    t : (K,) ndarray
        Ray parameter of the hit (``inf`` for none).
    prim : (K,) ndarray of int32
        Primitive index (-1 for none).
    face : (K,) ndarray of int8
    """
    k = d.shape[0]
    t = np.full(k, np.inf)
    prim = np.full(k, -1, dtype=np.int32)
    face = np.zeros(k, dtype=np.int8)
    ids = range(packed.n_prims) if prims is None else prims
    for i in ids:
        i = int(i)
        if i < packed.n_boxes:
            ti, fi = _hit_box(o, d, packed.boxes[i])
        else:
            ti, fi = _hit_cyl(o, d, packed.cyls[i - packed.n_boxes])
        better = ti < t
        t = np.where(better, ti, t)
        prim = np.where(better, np.int32(i), prim)
        face = np.where(better, fi, face)
    return t, prim, face


def screen_boxes(cam: Camera, packed: PackedScene) -> NDArray[np.int64]:
    """Pixel bounding box ``(r0, r1, c0, c1)`` (half-open) of each primitive in ``cam``.

    Empty boxes (``r0 >= r1``) for primitives entirely behind the camera or off screen.
    Primitives reaching behind the camera's plane get the whole image (conservative).
    """
    h, w = cam.height, cam.width
    # the 8 corners of each primitive's (yawed) footprint box at its bottom and top
    x, y, hx, hy, z0, z1, c, s = (packed.boxes[:, q : q + 1] for q in range(8))
    u = np.array([[-1.0, 1.0, 1.0, -1.0]]) * hx
    v = np.array([[-1.0, -1.0, 1.0, 1.0]]) * hy
    bx, by = x + c * u - s * v, y + s * u + c * v
    cx, cy, r, cz0, cz1 = (packed.cyls[:, q : q + 1] for q in range(5))
    cxs = cx + r * np.array([[-1.0, 1.0, 1.0, -1.0]])
    cys = cy + r * np.array([[-1.0, -1.0, 1.0, 1.0]])
    px = np.concatenate([bx, cxs]).reshape(-1, 4)
    py = np.concatenate([by, cys]).reshape(-1, 4)
    zlo = np.concatenate([z0, cz0]).reshape(-1, 1)
    zhi = np.concatenate([z1, cz1]).reshape(-1, 1)
    n = px.shape[0]
    pts = np.stack(
        [
            np.concatenate([px, px], axis=1),
            np.concatenate([py, py], axis=1),
            np.concatenate([np.repeat(zlo, 4, 1), np.repeat(zhi, 4, 1)], axis=1),
        ],
        axis=-1,
    )  # (n, 8, 3)
    z, col, row = cam.project(pts.reshape(-1, 3))
    z, col, row = z.reshape(n, 8), col.reshape(n, 8), row.reshape(n, 8)
    behind = np.all(z <= _NEAR, axis=1)
    straddle = np.any(z <= _NEAR, axis=1) & ~behind
    with np.errstate(invalid="ignore"):
        out = np.stack(
            [
                np.clip(np.floor(row.min(axis=1)) - 1, 0, h),
                np.clip(np.ceil(row.max(axis=1)) + 2, 0, h),
                np.clip(np.floor(col.min(axis=1)) - 1, 0, w),
                np.clip(np.ceil(col.max(axis=1)) + 2, 0, w),
            ],
            axis=1,
        )
    out = np.where(straddle[:, None], np.array([0, h, 0, w]), out)
    out = np.where(behind[:, None], 0, out)
    return np.asarray(out, dtype=np.int64)


def cast_pinhole(
    cam: Camera, packed: PackedScene
) -> tuple[F64, NDArray[np.int32], NDArray[np.int8]]:
    """Cast every pixel of ``cam``, testing each primitive only inside its screen box.

    Returns ``t`` (axial depth, ``inf`` for sky), ``prim`` and ``face``, each ``(H, W)``.
    """
    h, w = cam.height, cam.width
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    dirs = cam.directions(rows, cols)
    t = np.full((h, w), np.inf)
    prim = np.full((h, w), -1, dtype=np.int32)
    face = np.zeros((h, w), dtype=np.int8)
    for i, (r0, r1, c0, c1) in enumerate(screen_boxes(cam, packed)):
        if r0 >= r1 or c0 >= c1:
            continue
        dd = dirs[r0:r1, c0:c1].reshape(-1, 3)
        ti, _pi, fi = cast(cam.centre, dd, packed, prims=np.array([i]))
        ti = ti.reshape(r1 - r0, c1 - c0)
        cur = t[r0:r1, c0:c1]
        better = ti < cur
        cur[better] = ti[better]
        prim[r0:r1, c0:c1][better] = i
        face[r0:r1, c0:c1][better] = fi.reshape(ti.shape)[better]
    return t, prim, face


def radiance_at(
    o: F64,
    d: F64,
    t: F64,
    prim: NDArray[np.int32],
    face: NDArray[np.int8],
    packed: PackedScene,
    du: F64,
    dv: F64,
) -> F64:
    """Radiance of each hit, texture filtered by the pixel footprint.

    Parameters
    ----------
    o, d : (3,) or (K, 3), (K, 3)
        Rays (as given to :func:`cast`).
    t, prim, face : (K,)
        Their hits.
    du, dv : (3,) ndarray
        Change of the ray direction per pixel step along a row and a column (the camera's
        ``right / focal_px`` and ``down / focal_px``): the pixel footprint comes from these
        ray differentials.

    Returns
    -------
    L : (K,) ndarray of float64
        Radiance (``packed.sky`` where nothing was hit).
    """
    out = np.full(t.shape, packed.sky, dtype=np.float64)
    hit = prim >= 0
    if not hit.any():
        return out
    oo = o if o.ndim == 1 else o[hit]
    dd, tt, pp, ff = d[hit], t[hit], prim[hit], face[hit]
    p = oo + tt[:, None] * dd
    k = tt.shape[0]
    n = np.zeros((k, 3))
    tan = np.zeros((k, 3))
    s = np.zeros(k)
    v = p[:, 2].copy()
    is_box = pp < packed.n_boxes
    top = ff >= 4
    top &= ff <= 5
    # top/bottom faces: world x, y
    n[top, 2] = np.where(ff[top] == 5, 1.0, -1.0)
    tan[top, 0] = 1.0
    s[top] = p[top, 0]
    v[top] = p[top, 1]
    # box sides: along-edge world coordinate, z
    side = is_box & ~top
    if side.any():
        b = packed.boxes[pp[side]]
        c, sn = b[:, 6], b[:, 7]
        fs = ff[side]
        sign = np.where(fs % 2 == 1, 1.0, -1.0)
        alongx = fs < 2  # normal along local x -> tangent along local y
        nx = np.where(alongx, c, -sn) * sign
        ny = np.where(alongx, sn, c) * sign
        tx = np.where(alongx, -sn, c)
        ty = np.where(alongx, c, sn)
        n[side, 0], n[side, 1] = nx, ny
        tan[side, 0], tan[side, 1] = tx, ty
        s[side] = tx * p[side, 0] + ty * p[side, 1]
    cyl = ~is_box & ~top
    if cyl.any():
        cy = packed.cyls[pp[cyl] - packed.n_boxes]
        lx, ly = p[cyl, 0] - cy[:, 0], p[cyl, 1] - cy[:, 1]
        r = cy[:, 2]
        n[cyl, 0], n[cyl, 1] = lx / r, ly / r
        tan[cyl, 0], tan[cyl, 1] = -ly / r, lx / r
        # mirrored arc length (r |phi|): continuous all round, so no seam
        phi = np.arctan2(ly, lx)
        s[cyl] = r * np.abs(phi)
        flip = np.where(phi < 0, -1.0, 1.0)
        tan[cyl, 0] *= flip
        tan[cyl, 1] *= flip
    bit = np.zeros((k, 3))
    bit[top, 1] = 1.0
    bit[~top, 2] = 1.0
    # ray differentials: dP = t (dd - (n.dd)/(n.d) d)
    nd = np.einsum("ij,ij->i", n, dd)
    nd = np.where(np.abs(nd) < 1e-12, -1e-12, nd)
    jac = []
    for dx in (du, dv):
        dp = tt[:, None] * (dx[None, :] - (n @ dx / nd)[:, None] * dd)
        jac.append((np.einsum("ij,ij->i", tan, dp), np.einsum("ij,ij->i", bit, dp)))
    (a0, a1), (b0, b1) = jac
    mat = packed.prim_mat[pp]
    scale = mat[:, 2]
    # singular values / major axis of the footprint Jacobian [a b]
    aa = a0 * a0 + b0 * b0
    bb = a0 * a1 + b0 * b1
    cc = a1 * a1 + b1 * b1
    half = 0.5 * (aa + cc)
    root = np.sqrt(0.25 * (aa - cc) ** 2 + bb * bb)
    fmaj = np.sqrt(half + root) / scale
    fmin = np.sqrt(np.maximum(half - root, 0.0)) / scale
    ang = 0.5 * np.arctan2(2 * bb, aa - cc)
    m = atlas().sample(
        packed.prim_tex[pp], s / scale, v / scale, fmaj, fmin, np.cos(ang), np.sin(ang)
    )
    shade = 0.8 + 0.2 * n[:, 2] + 0.1 * (0.6 * n[:, 0] + 0.8 * n[:, 1])
    refl = mat[:, 0] * np.maximum(1.0 + mat[:, 1] * m, 0.02)
    out[hit] = mat[:, 3] * shade * refl
    return out


def cast_hidden(
    cam: Camera, packed: PackedScene, prim: NDArray[np.int32], mask: NDArray[np.bool_]
) -> tuple[F64, F64]:
    """The surface behind the visible one at the ``mask`` pixels of ``cam``.

    Each masked pixel's ray is cast again with the primitive it saw (``prim``) left out,
    which for the solids here (convex) is the next surface along the ray.

    Returns
    -------
    radiance2, depth2 : (H, W) ndarray of float64
        NaN outside ``mask``; ``depth2`` is ``inf`` (and ``radiance2`` the sky) where the
        ray meets nothing else.
    """
    h, w = cam.height, cam.width
    rad2 = np.full((h, w), np.nan)
    dep2 = np.full((h, w), np.nan)
    rows, cols = np.nonzero(mask & (prim >= 0))
    if rows.size == 0:
        return rad2, dep2
    dirs = cam.directions(rows.astype(np.float64), cols.astype(np.float64))
    own = prim[rows, cols]
    t = np.full(rows.size, np.inf)
    pr = np.full(rows.size, -1, dtype=np.int32)
    fc = np.zeros(rows.size, dtype=np.int8)
    for i in range(packed.n_prims):
        sel = np.flatnonzero(own != i)
        if sel.size == 0:
            continue
        ti, _, fi = cast(cam.centre, dirs[sel], packed, prims=np.array([i]))
        better = ti < t[sel]
        idx = sel[better]
        t[idx] = ti[better]
        pr[idx] = i
        fc[idx] = fi[better]
    rad = radiance_at(
        cam.centre, dirs, t, pr, fc, packed, cam.right / cam.focal_px, cam.down / cam.focal_px
    )
    rad2[rows, cols] = rad
    dep2[rows, cols] = t
    return rad2, dep2
