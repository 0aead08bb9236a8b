"""The camera rig: lenses, sensor, mount and focus settings, and the thin-lens optics.

The rig is the single description of the hardware that the simulator renders, the
rig calculator predicts from, and the safety layer checks the floor against.
Units are SI throughout (metres, radians inside; degrees only where named ``_deg``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Rig", "blur_diameter_m"]


def blur_diameter_m(
    distance_m: ArrayLike, focus_m: float, *, focal_length_m: float, f_number: float
) -> NDArray[np.float64]:
    """Thin-lens blur-circle diameter on the sensor.

    ``c = f**2 |d - s| / (N d (s - f))`` for an object at axial distance ``d`` with the
    lens focused at ``s``. Blur is linear in dioptres (``1/d``).

    Parameters
    ----------
    distance_m : array_like, m
        Axial object distance(s); ``inf`` is allowed.
    focus_m : float, m
        Focus distance ``s`` (must exceed the focal length).
    focal_length_m, f_number : float
        Lens focal length (m) and f-number.

    Returns
    -------
    c : ndarray, m
        Blur-circle diameter on the sensor, same shape as ``distance_m``.

    Examples
    --------
    >>> float(blur_diameter_m(1.0, 1.0, focal_length_m=0.012, f_number=1.4))
    0.0
    """
    d = np.asarray(distance_m, dtype=np.float64)
    f, s = focal_length_m, focus_m
    # |d - s| / d == |1 - s/d|; written in dioptres so that d = inf is exact.
    with np.errstate(divide="ignore"):
        inv_d = np.where(np.isinf(d), 0.0, 1.0 / d)
    return np.asarray(f * f * np.abs(1.0 - s * inv_d) / (f_number * (s - f)), dtype=np.float64)


def _positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"Rig.{name}: expected a positive number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"Rig.{name}: expected a positive finite number, got {value!r}")
    return v


@dataclass(frozen=True)
class Rig:
    """A rig of ``n`` fixed-focus cameras looking at the same scene.

    Defaults are the paper's rig (DESIGN §4): 12 mm lenses wide open (f/1.4), 2/3-inch
    sensors (8.8 x 6.6 mm) delivered at 640x480, focus at 0.4, 1 and 2 m, mounted at
    0.82 m and pitched 35 degrees down.

    Parameters
    ----------
    focal_length_m : float, m
    f_number : float
    sensor_width_m, sensor_height_m : float, m
    width_px, height_px : int
        Delivered image size.
    focus_m : tuple of float, m
        Focus distance of each camera, **nearest first**.
    height_m : float, m
        Height of the cameras' optical centres above the floor.
    pitch_deg : float, degrees
        Downward pitch of the optical axes from horizontal.
    spacing_m : float, m
        Lateral distance between adjacent cameras (the middle camera is on the
        robot's axis; camera ``i`` sits at ``y = (mid - i) * spacing_m``, so camera 0 is on
        the left).
    convergence_m : float, m
        Distance along the rig's axis at which the cameras' optical axes cross (the
        paper's "small vergence"); ``inf`` for parallel axes.
    forward_m : float, m
        Forward offset of the optical centres from the robot's centre.
    grid : (rows, cols)
        Depth-map grid.
    """

    focal_length_m: float = 0.012
    f_number: float = 1.4
    sensor_width_m: float = 0.0088
    sensor_height_m: float = 0.0066
    width_px: int = 640
    height_px: int = 480
    focus_m: tuple[float, ...] = (0.4, 1.0, 2.0)
    height_m: float = 0.82
    pitch_deg: float = 35.0
    spacing_m: float = 0.045
    convergence_m: float = 1.0
    forward_m: float = 0.15
    grid: tuple[int, int] = field(default=(5, 8))

    def __post_init__(self) -> None:
        for name in ("focal_length_m", "f_number", "sensor_width_m", "sensor_height_m",
                     "height_m", "convergence_m"):
            if name == "convergence_m" and self.convergence_m == math.inf:
                continue
            _positive(name, getattr(self, name))
        if not (math.isfinite(self.spacing_m) and self.spacing_m >= 0):
            raise ValueError(f"Rig.spacing_m: expected a finite number >= 0, got {self.spacing_m!r}")
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or isinstance(v, bool) or v < 2:
                raise ValueError(f"Rig.{name}: expected an integer >= 2, got {v!r}")
        focus = tuple(float(s) for s in self.focus_m)
        object.__setattr__(self, "focus_m", focus)
        if len(focus) < 2:
            raise ValueError(f"Rig.focus_m: expected at least 2 focus distances, got {focus!r}")
        for s in focus:
            if not math.isfinite(s) or s <= self.focal_length_m:
                raise ValueError(
                    f"Rig.focus_m: every focus distance must be finite and beyond the focal "
                    f"length ({self.focal_length_m} m), got {focus!r}"
                )
        if any(b <= a for a, b in zip(focus, focus[1:], strict=False)):
            raise ValueError(f"Rig.focus_m: expected strictly increasing (nearest first), got {focus!r}")
        if not (-90.0 < float(self.pitch_deg) < 90.0):
            raise ValueError(f"Rig.pitch_deg: expected a pitch in (-90, 90) degrees, got {self.pitch_deg!r}")
        g = tuple(self.grid)
        if len(g) != 2 or not all(isinstance(x, int | np.integer) and x >= 1 for x in g):
            raise ValueError(f"Rig.grid: expected (rows, cols) of positive integers, got {self.grid!r}")
        object.__setattr__(self, "grid", (int(g[0]), int(g[1])))

    # ----------------------------------------------------------------- basics
    @property
    def n_cameras(self) -> int:
        return len(self.focus_m)

    @property
    def pixel_pitch_m(self) -> float:
        """Pixel pitch on the sensor (m); the horizontal pitch (square pixels assumed)."""
        return self.sensor_width_m / self.width_px

    @property
    def pitch_rad(self) -> float:
        return math.radians(self.pitch_deg)

    def image_distance_m(self, camera: int) -> float:
        """Lens-to-sensor distance of ``camera`` (thin lens focused at its focus distance).

        The near-focused camera sits farther from its lens and magnifies more ("focus
        breathing": ~2.5 % between 0.4 m and 2 m with the paper's lenses).
        """
        f, s = self.focal_length_m, self.focus_m[camera]
        return f * s / (s - f)

    def focal_px(self, camera: int) -> float:
        """Effective focal length of ``camera`` in pixels, including focus breathing."""
        return self.image_distance_m(camera) / self.pixel_pitch_m

    def blur_px(self, distance_m: ArrayLike, camera: int) -> NDArray[np.float64]:
        """Blur-circle diameter in pixels of ``camera`` for objects at ``distance_m``."""
        c = blur_diameter_m(
            distance_m, self.focus_m[camera], focal_length_m=self.focal_length_m,
            f_number=self.f_number,
        )
        return c / self.pixel_pitch_m

    def crossovers_m(self) -> list[float]:
        """Distances at which adjacent cameras blur equally, nearest first.

        With ``c_i = (f**2 / N) k_i |1/s_i - 1/d|`` and ``k_i = s_i / (s_i - f)``, equal blur
        of cameras focused at ``s1 < s2`` falls at the dioptre ``1/d = (k1/s1 + k2/s2) /
        (k1 + k2)``: close to the harmonic mean of ``s1`` and ``s2``, and independent of
        ``N`` when the lenses share it (0.569 m and 1.332 m for the paper's rig).
        """
        f = self.focal_length_m
        out = []
        for a, b in zip(self.focus_m, self.focus_m[1:], strict=False):
            ka, kb = a / (a - f), b / (b - f)
            out.append((ka + kb) / (ka / a + kb / b))
        return out

    def camera_offsets(self) -> list[tuple[float, float, float]]:
        """Per camera ``(x, y, toe_in_rad)`` in the robot frame (x forward, y left).

        ``toe_in_rad`` is the yaw of each camera's axis (CCW positive) that makes the axes
        cross at ``convergence_m`` ahead along the rig's (pitched) axis.
        """
        n = self.n_cameras
        mid = (n - 1) / 2.0
        out = []
        for i in range(n):
            y = (mid - i) * self.spacing_m
            yaw = 0.0 if math.isinf(self.convergence_m) else -math.atan2(y, self.convergence_m)
            out.append((self.forward_m, y, yaw))
        return out

    # ------------------------------------------------------------- overrides
    def with_updates(self, **changes: Any) -> Rig:
        """A copy with fields changed; unknown names raise with a did-you-mean."""
        known = {f.name for f in fields(self)}
        for k in changes:
            if k not in known:
                from focusnav._util import did_you_mean

                raise KeyError(f"Rig has no parameter {k!r}{did_you_mean(k, known)}")
        return replace(self, **changes)
