"""Geometric primitives of a simulated world: the contract between worlds and the renderer.

Everything solid is a yaw-rotated box or a vertical cylinder, in the world frame
(REP-103: x forward at yaw 0, y left, z up, metres). Floors are boxes whose top face is
walkable (``kind="floor"``): a raised step is a floor box with a higher top, a dropoff is a
region where the nearest floor below is far down. The risers between floor levels are the
boxes' side faces, so steps and stairs render without special cases.

A :class:`Scene` is what the renderer and the collision checker see at one instant:
the static primitives plus the dynamic ones (people) at their current positions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

__all__ = ["Box", "Cylinder", "Material", "Scene"]

Kind = Literal["floor", "obstacle", "person"]


@dataclass(frozen=True)
class Material:
    """Surface appearance.

    Parameters
    ----------
    texture : str
        Name of a procedural texture (see ``focusnav.sim.textures``), e.g. ``"carpet"``,
        ``"concrete"``, ``"asphalt"``, ``"tiles"``, ``"grass"``, ``"bush"``,
        ``"wall_rich"``, ``"wall_plain"``, ``"paint"`` (textureless), ``"cloth"``.
    albedo : float
        Mean reflectance in (0, 1].
    contrast : float
        Multiplier of the texture's own contrast (0 gives a uniform surface).
    scale : float
        Multiplier of the texture's spatial scale (2 makes features twice as large).
    """

    texture: str = "carpet"
    albedo: float = 0.5
    contrast: float = 1.0
    scale: float = 1.0


@dataclass(frozen=True)
class Box:
    """A solid box: centre ``(x, y)``, extents ``(lx, ly)`` before yaw, heights ``z0 < z1``."""

    x: float
    y: float
    lx: float
    ly: float
    z0: float
    z1: float
    yaw: float = 0.0
    material: Material = field(default_factory=Material)
    light: float = 1.0
    kind: Kind = "obstacle"
    name: str = ""

    def contains_xy(self, px: float, py: float, margin: float = 0.0) -> bool:
        """Whether the point lies inside the footprint grown by ``margin`` (a square grow)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = px - self.x, py - self.y
        u, v = c * dx + s * dy, -s * dx + c * dy
        return abs(u) <= self.lx / 2 + margin and abs(v) <= self.ly / 2 + margin

    def distance_xy(self, px: float, py: float) -> float:
        """Horizontal distance from the point to the footprint (0 inside)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = px - self.x, py - self.y
        u, v = c * dx + s * dy, -s * dx + c * dy
        ex = max(abs(u) - self.lx / 2, 0.0)
        ey = max(abs(v) - self.ly / 2, 0.0)
        return math.hypot(ex, ey)


@dataclass(frozen=True)
class Cylinder:
    """A solid vertical cylinder: axis at ``(x, y)``, ``radius``, heights ``z0 < z1``."""

    x: float
    y: float
    radius: float
    z0: float
    z1: float
    material: Material = field(default_factory=lambda: Material("cloth"))
    light: float = 1.0
    kind: Kind = "obstacle"
    name: str = ""

    def distance_xy(self, px: float, py: float) -> float:
        """Horizontal distance from the point to the footprint (0 inside)."""
        return max(math.hypot(px - self.x, py - self.y) - self.radius, 0.0)


Primitive = Box | Cylinder


@dataclass(frozen=True)
class Scene:
    """Everything visible at one instant.

    Parameters
    ----------
    primitives : tuple of Box or Cylinder
    illuminance : float
        Global light level multiplying every surface's radiance (1 = bright indoor room;
        outdoor sun is ~10-50 before the ND filter).
    sky : float
        Radiance of rays that hit nothing (uniform, hence textureless).
    """

    primitives: tuple[Primitive, ...]
    illuminance: float = 1.0
    sky: float = 0.6
