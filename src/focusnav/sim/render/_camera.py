"""Camera poses of the rig and the packed scene the ray casters read."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, is_real
from focusnav.rig import Rig
from focusnav.sim.primitives import Box, Cylinder, Material, Scene
from focusnav.sim.textures import texture_index

__all__ = ["Camera", "PackedScene", "cameras", "pack_scene"]


@dataclass(frozen=True)
class Camera:
    """A pinhole camera (the chief rays of a thin lens).

    ``centre`` is the optical centre in the world (m); ``forward``, ``right`` and ``down``
    are the unit axes of the camera (image columns grow along ``right``, rows along
    ``down``). A pixel ``(row, col)`` has the ray direction
    ``forward + ((col - cx) * right + (row - cy) * down) / focal_px``, whose forward component
    is 1, so the ray parameter of a hit *is* its axial depth.
    """

    centre: NDArray[np.float64]
    forward: NDArray[np.float64]
    right: NDArray[np.float64]
    down: NDArray[np.float64]
    focal_px: float
    cx: float
    cy: float
    width: int
    height: int

    def directions(
        self, rows: NDArray[np.float64], cols: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Ray directions, shape ``rows.shape + (3,)``, forward component 1."""
        a = ((cols - self.cx) / self.focal_px)[..., None]
        b = ((rows - self.cy) / self.focal_px)[..., None]
        return np.asarray(self.forward + a * self.right + b * self.down, dtype=np.float64)

    def with_margin(self, margin: int) -> Camera:
        """The same camera with an image grown by ``margin`` pixels on every side."""
        return Camera(
            self.centre,
            self.forward,
            self.right,
            self.down,
            self.focal_px,
            self.cx + margin,
            self.cy + margin,
            self.width + 2 * margin,
            self.height + 2 * margin,
        )

    def project(
        self, pts: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """World points ``(K, 3)`` to ``(depth, col, row)``."""
        d = pts - self.centre
        z = d @ self.forward
        with np.errstate(divide="ignore", invalid="ignore"):
            col = self.cx + self.focal_px * (d @ self.right) / z
            row = self.cy + self.focal_px * (d @ self.down) / z
        return z, col, row


def cameras(rig: Rig, pose: tuple[float, float, float], *, base_z: float = 0.0) -> list[Camera]:
    """The rig's cameras for the robot at ``pose = (x, y, yaw)`` standing at height ``base_z``.

    Camera ``i`` sits at ``rig.camera_offsets()[i]`` in the robot frame, at height
    ``base_z + rig.height_m``, yawed by its toe-in and pitched down by ``rig.pitch_deg``;
    its principal point is the image centre and its focal length ``rig.focal_px(i)``
    (focus breathing included).
    """
    x, y, yaw = (float(v) for v in pose)
    th = rig.pitch_rad
    out = []
    for i, (fx, fy, toe) in enumerate(rig.camera_offsets()):
        c, s = math.cos(yaw), math.sin(yaw)
        centre = np.array([x + c * fx - s * fy, y + s * fx + c * fy, base_z + rig.height_m])
        psi = yaw + toe
        forward = np.array(
            [math.cos(th) * math.cos(psi), math.cos(th) * math.sin(psi), -math.sin(th)]
        )
        right = np.array([math.sin(psi), -math.cos(psi), 0.0])
        down = np.cross(forward, right)
        out.append(
            Camera(
                centre=centre,
                forward=forward,
                right=right,
                down=down,
                focal_px=rig.focal_px(i),
                cx=(rig.width_px - 1) / 2.0,
                cy=(rig.height_px - 1) / 2.0,
                width=rig.width_px,
                height=rig.height_px,
            )
        )
    return out


@dataclass(frozen=True)
class PackedScene:
    """A :class:`~focusnav.sim.primitives.Scene` as flat arrays.

    Attributes
    ----------
    boxes : (nb, 8) float64
        ``x, y, half_lx, half_ly, z0, z1, cos(yaw), sin(yaw)``.
    cyls : (nc, 5) float64
        ``x, y, radius, z0, z1``.
    prim_tex : (nb + nc,) int32
        Texture index of each primitive (boxes first, then cylinders).
    prim_mat : (nb + nc, 4) float64
        ``albedo, contrast, scale, light * illuminance`` of each primitive.
    sky : float
        Radiance of rays that hit nothing (``scene.sky * scene.illuminance``).
    """

    boxes: NDArray[np.float64]
    cyls: NDArray[np.float64]
    prim_tex: NDArray[np.int32]
    prim_mat: NDArray[np.float64]
    sky: float

    @property
    def n_boxes(self) -> int:
        return int(self.boxes.shape[0])

    @property
    def n_prims(self) -> int:
        return int(self.boxes.shape[0] + self.cyls.shape[0])


def pack_scene(scene: Scene) -> PackedScene:
    """Flatten a scene for the ray casters, validating it once."""
    if not isinstance(scene, Scene):
        raise ConfigError(
            f"scene: expected a focusnav.sim.primitives.Scene, got {type(scene).__name__}"
        )
    for name in ("illuminance", "sky"):
        v = getattr(scene, name)
        if not (is_real(v) and math.isfinite(v) and v >= 0):
            raise ConfigError(f"scene.{name}: expected a finite number >= 0, got {v!r}")
    boxes, cyls, btex, ctex, bmat, cmat = [], [], [], [], [], []
    where: list[list[int]] = [[], []]  # the scene index of each box, each cylinder
    for i, p in enumerate(scene.primitives):
        if not isinstance(p, Box | Cylinder):
            raise ConfigError(
                f"scene.primitives[{i}]: expected a Box or Cylinder, got {type(p).__name__}"
            )
        m = p.material
        if not isinstance(m, Material):
            raise ConfigError(
                f"scene.primitives[{i}] ({p.name or type(p).__name__}): material: expected a "
                f"focusnav.sim.Material, e.g. Material({m!r}) for a texture name, got {m!r}"
            )
        tex = texture_index(m.texture)
        if not (0 < m.albedo <= 1) or m.contrast < 0 or m.scale <= 0:
            raise ConfigError(
                f"scene.primitives[{i}] ({p.name or type(p).__name__}): material needs "
                f"0 < albedo <= 1, contrast >= 0, scale > 0; got {m!r}"
            )
        if not (is_real(p.light) and math.isfinite(p.light) and p.light >= 0):
            raise ConfigError(
                f"scene.primitives[{i}] ({p.name or type(p).__name__}): light: expected a "
                f"finite number >= 0, got {p.light!r}"
            )
        mat = [m.albedo, m.contrast, m.scale, p.light * scene.illuminance]
        if isinstance(p, Box):
            if not (p.lx > 0 and p.ly > 0 and p.z1 > p.z0):
                raise ConfigError(
                    f"scene.primitives[{i}] ({p.name or 'Box'}): expected lx > 0, ly > 0, "
                    f"z1 > z0; got lx={p.lx}, ly={p.ly}, z0={p.z0}, z1={p.z1}"
                )
            boxes.append(
                [p.x, p.y, p.lx / 2, p.ly / 2, p.z0, p.z1, math.cos(p.yaw), math.sin(p.yaw)]
            )
            btex.append(tex)
            bmat.append(mat)
            where[0].append(i)
        else:
            if not (p.radius > 0 and p.z1 > p.z0):
                raise ConfigError(
                    f"scene.primitives[{i}] ({p.name or 'Cylinder'}): expected radius > 0, "
                    f"z1 > z0; got radius={p.radius}, z0={p.z0}, z1={p.z1}"
                )
            cyls.append([p.x, p.y, p.radius, p.z0, p.z1])
            ctex.append(tex)
            cmat.append(mat)
            where[1].append(i)
    packed = PackedScene(
        boxes=np.array(boxes, dtype=np.float64).reshape(-1, 8),
        cyls=np.array(cyls, dtype=np.float64).reshape(-1, 5),
        prim_tex=np.array(btex + ctex, dtype=np.int32),
        prim_mat=np.array(bmat + cmat, dtype=np.float64).reshape(-1, 4),
        sky=float(scene.sky * scene.illuminance),
    )
    # a NaN passes every comparison above as False only where the test is written "not
    # (ok)"; a position or yaw is not compared at all: check every number once, at the end
    # (this runs for every frame: the names are made only for the message)
    for arr, index in (
        (packed.boxes, where[0]),
        (packed.cyls, where[1]),
        (packed.prim_mat, where[0] + where[1]),  # albedo, contrast, scale, light
    ):
        bad = ~np.isfinite(arr).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            p = scene.primitives[index[k]]
            raise ConfigError(
                f"scene.primitives[{index[k]}] ({p.name or type(p).__name__}): expected finite "
                f"numbers, got {arr[k].tolist()}"
            )
    return packed
