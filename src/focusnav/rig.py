"""The camera rig: lenses, sensor, mount and focus settings, and the thin-lens optics.

The rig is the single description of the hardware that the simulator renders, the
rig calculator predicts from, and the safety layer checks the floor against.
Units are SI throughout (metres, radians inside; degrees only where named ``_deg``).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special

from focusnav._util import ConfigError, did_you_mean, is_real

__all__ = ["FloorPrediction", "Rig", "blur_diameter_m"]

#: Largest |Rig.forward_m| (m): the cameras ride on the robot, not a metre off it.
MAX_FORWARD_M = 1.0
#: Largest Rig.height_m (m): cameras on a robot, not on a tower (and the floor's depths,
#: height over a sine, stay finite numbers).
MAX_HEIGHT_M = 100.0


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

    Raises
    ------
    ConfigError
        A lens value that is not a positive finite number, a focus distance not beyond the
        focal length, or distances that are not numbers.
    """
    f = _lens_number("focal_length_m", focal_length_m)
    n = _lens_number("f_number", f_number)
    s = _lens_number("focus_m", focus_m)
    if s <= f:
        raise ConfigError(
            f"focus_m: {s!r} m is not beyond the focal length {f!r} m (a thin lens focuses "
            "only beyond it; in metres, not millimetres)"
        )
    raw = np.asarray(distance_m) if not isinstance(distance_m, str) else None
    if raw is None or raw.dtype.kind not in "iuf":  # None, a bool or text is no distance
        raise ConfigError(f"distance_m: expected distances in metres, got {distance_m!r}")
    d = raw.astype(np.float64)
    # |d - s| / d == |1 - s/d|; written in dioptres so that d = inf is exact.
    with np.errstate(divide="ignore"):
        inv_d = np.where(np.isinf(d), 0.0, 1.0 / d)
    return np.asarray(f * f * np.abs(1.0 - s * inv_d) / (n * (s - f)), dtype=np.float64)


def _lens_number(name: str, value: Any) -> float:
    if not is_real(value):
        raise ConfigError(f"{name}: expected a positive number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name}: expected a positive finite number, got {value!r}")
    return v


@functools.lru_cache(maxsize=8)
def _sad_table(base_blur_px: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Expected SAD per pixel of a scale-invariant texture versus pillbox diameter.

    The texture is a stationary Gaussian random field with power spectrum ``1/|k|**2``
    (cycles/px, band-limited to the pixel grid's Nyquist square). After a pillbox of
    diameter ``b`` px (OTF ``2 J1(pi b rho) / (pi b rho)``) and a Gaussian of standard
    deviation ``base_blur_px`` px, a neighbour difference is Gaussian with variance
    ``sum_k P(k) |H(k)|**2 4 sin(pi k_x)**2``, so ``E|diff| = sqrt(2/pi) * std``. The
    measure is isotropic, so the vertical difference adds the same amount. Returned
    normalised to 1 at ``b = 0``, on a table of diameters (0 and 0.01-1000 px, log-spaced).
    """
    n = 256
    i = np.fft.fftfreq(n, d=1.0 / n).astype(np.int64)  # integer frequencies
    ix, iy = np.meshgrid(i, i, indexing="xy")
    r2 = ix * ix + iy * iy  # rho = sqrt(r2) / n: the OTF depends on r2 only
    kx = ix / n
    with np.errstate(divide="ignore"):
        power = np.where(r2 > 0, n * n / np.where(r2 > 0, r2, 1), 0.0)
    rho_all = np.sqrt(r2) / n
    gauss2 = np.exp(-4.0 * (math.pi * base_blur_px * rho_all) ** 2)
    weight = np.bincount(
        r2.ravel(), weights=(power * gauss2 * 4.0 * np.sin(math.pi * kx) ** 2).ravel()
    )
    keep = np.flatnonzero(weight)
    weight = weight[keep]
    rho = np.sqrt(keep) / n
    b = np.concatenate([[0.0], np.geomspace(0.01, 1000.0, 400)])
    s = np.empty_like(b)
    for j, diameter in enumerate(b):
        x = math.pi * diameter * rho
        otf = np.ones_like(x)
        nz = x > 1e-12
        otf[nz] = 2.0 * special.j1(x[nz]) / x[nz]
        s[j] = math.sqrt(float(np.dot(weight, otf * otf)))
    s /= s[0]
    b.setflags(write=False)
    s.setflags(write=False)
    return b, s


@dataclass(frozen=True)
class FloorPrediction:
    """What a bare, textured floor should read, per depth-map row (top to bottom).

    Attributes
    ----------
    crossovers_m : tuple of float, m
        Equal-blur distances of adjacent cameras, nearest first.
    image_rows : tuple of (start, stop)
        Image rows (half-open) of each grid row: ``r*H//rows`` to ``(r+1)*H//rows``.
    depth_m : (rows, 2) ndarray, m
        Floor axial depth ``(near, far)`` over each row through the middle camera (near =
        the row's bottom edge); ``inf`` where the row reaches the horizon.
    labels : (rows,) ndarray of int8
        Predicted label (``n-1`` nearest ... 0 far), -1 where the row sees no floor.
    margin : (rows,) ndarray of float64
        Predicted sharpness ratio winner / runner-up (>= 1); NaN without floor.
    sharpness : (n, rows) ndarray of float64
        Mean expected SAD per image row, relative to an in-focus image (1.0), per camera
        (nearest focus first); NaN without floor.
    ambiguous : (rows,) bool ndarray
        A crossover distance falls inside the row's depth range: part of the row favours
        one camera, part another, and the label hangs on the aggregate.
    """

    crossovers_m: tuple[float, ...]
    image_rows: tuple[tuple[int, int], ...]
    depth_m: NDArray[np.float64]
    labels: NDArray[np.int8]
    margin: NDArray[np.float64]
    sharpness: NDArray[np.float64]
    ambiguous: NDArray[np.bool_]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``crossovers_m``, ``floor_labels``, ``floor_margin``,
        ``floor_depth_m`` (``[near, far]`` per row, ``null`` for infinity),
        ``floor_ambiguous``, ``floor_image_rows``, ``floor_sharpness``."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "crossovers_m": [float(c) for c in self.crossovers_m],
            "floor_labels": [int(x) for x in self.labels],
            "floor_margin": [num(x) for x in self.margin],
            "floor_depth_m": [[num(a), num(b)] for a, b in self.depth_m],
            "floor_ambiguous": [bool(x) for x in self.ambiguous],
            "floor_image_rows": [list(r) for r in self.image_rows],
            "floor_sharpness": [[num(x) for x in cam] for cam in self.sharpness],
        }


def _number(name: str, value: Any, expected: str = "a number") -> float:
    """``value`` as a float if it is a real number (not a bool, a string or None)."""
    if not is_real(value):
        raise ConfigError(f"Rig.{name}: expected {expected}, got {value!r}")
    return float(value)


def _positive(name: str, value: float) -> float:
    v = _number(name, value, "a positive number")
    if not math.isfinite(v) or v <= 0:
        raise ConfigError(f"Rig.{name}: expected a positive finite number, got {value!r}")
    return v


#: Rig fields that must be positive numbers (``convergence_m`` may also be ``inf``), and
#: the ones that may be any finite number.
_POSITIVE_FIELDS = (
    "focal_length_m",
    "f_number",
    "sensor_width_m",
    "sensor_height_m",
    "height_m",
    "convergence_m",
)
_FINITE_FIELDS = ("spacing_m", "forward_m", "pitch_deg")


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
        The pixels are square, ``sensor_width_m / width_px`` on a side: an image whose aspect
        ratio is not the sensor's (160x90 on a 4:3 sensor) is a crop of it.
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
        for name in _POSITIVE_FIELDS:
            if name == "convergence_m" and self.convergence_m == math.inf:
                continue
            _positive(name, getattr(self, name))
        for name in _FINITE_FIELDS:
            v = _number(name, getattr(self, name), "a finite number")
            if not math.isfinite(v):
                raise ConfigError(f"Rig.{name}: expected a finite number, got {v!r}")
        if not self.spacing_m >= 0:
            raise ConfigError(
                f"Rig.spacing_m: expected a finite number >= 0, got {self.spacing_m!r}"
            )
        if not self.height_m <= MAX_HEIGHT_M:
            raise ConfigError(
                f"Rig.height_m: expected a mount height up to {MAX_HEIGHT_M:g} m, "
                f"got {self.height_m!r}"
            )
        if not abs(self.forward_m) <= MAX_FORWARD_M:
            raise ConfigError(
                f"Rig.forward_m: expected an offset within +-{MAX_FORWARD_M} m of the robot's "
                f"centre, got {self.forward_m!r}"
            )
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or isinstance(v, bool) or v < 2:
                raise ConfigError(f"Rig.{name}: expected an integer >= 2, got {v!r}")
            object.__setattr__(self, name, int(v))
        # NumPy numbers kept as Python ones (float64 arithmetic, JSON), as focus_m and grid
        for name in (*_POSITIVE_FIELDS, *_FINITE_FIELDS):
            object.__setattr__(self, name, float(getattr(self, name)))
        if isinstance(self.focus_m, str) or not isinstance(self.focus_m, Sequence | np.ndarray):
            raise ConfigError(
                f"Rig.focus_m: expected a list of focus distances in m, got {self.focus_m!r}"
            )
        focus = tuple(_number("focus_m", s, "a list of focus distances in m") for s in self.focus_m)
        object.__setattr__(self, "focus_m", focus)
        if len(focus) < 2:
            raise ConfigError(f"Rig.focus_m: expected at least 2 focus distances, got {focus!r}")
        for s in focus:
            if not math.isfinite(s) or s <= self.focal_length_m:
                raise ConfigError(
                    f"Rig.focus_m: every focus distance must be finite and beyond the focal "
                    f"length ({self.focal_length_m} m), got {focus!r}"
                )
        if any(b <= a for a, b in itertools.pairwise(focus)):
            raise ConfigError(
                f"Rig.focus_m: expected strictly increasing (nearest first), got {focus!r}"
            )
        if not (-90.0 < float(self.pitch_deg) < 90.0):
            raise ConfigError(
                f"Rig.pitch_deg: expected a pitch in (-90, 90) degrees, got {self.pitch_deg!r}"
            )
        g = tuple(self.grid) if isinstance(self.grid, Sequence | np.ndarray) else ()
        if len(g) != 2 or not all(
            isinstance(x, int | np.integer) and not isinstance(x, bool) and x >= 1 for x in g
        ):
            raise ConfigError(
                f"Rig.grid: expected (rows, cols) of positive integers, got {self.grid!r}"
            )
        object.__setattr__(self, "grid", (int(g[0]), int(g[1])))
        for n, px, name, what in (
            (self.grid[0], self.height_px, "height_px", "rows"),
            (self.grid[1], self.width_px, "width_px", "columns"),
        ):
            if n > px:  # some grid cells would hold no pixel at all
                raise ConfigError(
                    f"Rig.grid: {n} {what} do not fit {px} px ({name}): every cell needs "
                    f"pixels (focusnav.depth_map needs 3 x 3 per cell)"
                )

    # ----------------------------------------------------------------- basics
    @property
    def n_cameras(self) -> int:
        """Number of cameras (one per focus distance)."""
        return len(self.focus_m)

    @property
    def pixel_pitch_m(self) -> float:
        """Pixel pitch on the sensor (m); the horizontal pitch (square pixels assumed)."""
        return self.sensor_width_m / self.width_px

    @property
    def pitch_rad(self) -> float:
        """Downward pitch of the rig, radians."""
        return math.radians(self.pitch_deg)

    def image_distance_m(self, camera: int) -> float:
        """Lens-to-sensor distance of ``camera`` (thin lens focused at its focus distance).

        The near-focused camera sits farther from its lens and magnifies more ("focus
        breathing": ~2.5 % between 0.4 m and 2 m with the paper's lenses).
        """
        f, s = self.focal_length_m, self.focus_m[self._camera(camera)]
        return f * s / (s - f)

    def focal_px(self, camera: int) -> float:
        """Effective focal length of ``camera`` in pixels, including focus breathing."""
        return self.image_distance_m(camera) / self.pixel_pitch_m

    def blur_px(self, distance_m: ArrayLike, camera: int) -> NDArray[np.float64]:
        """Blur-circle diameter in pixels of ``camera`` for objects at ``distance_m``."""
        c = blur_diameter_m(
            distance_m,
            self.focus_m[self._camera(camera)],
            focal_length_m=self.focal_length_m,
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
        for a, b in itertools.pairwise(self.focus_m):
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

    # ------------------------------------------------------ floor prediction
    def paper_pattern(self) -> tuple[int, ...]:
        """The paper's bare-floor pattern for this grid, top to bottom.

        'Far' (0) in every row but the bottom two, which read 'medium' (1): ``(0, 0, 0, 1,
        1)`` for the paper's five rows (a one- or two-row grid is all 'medium').
        """
        rows = self.grid[0]
        return tuple([0] * max(rows - 2, 0) + [1] * min(rows, 2))

    def floor_depth_m(self, camera: int | None = None) -> NDArray[np.float64]:
        """Axial depth of a bare floor at each image row's centre, top to bottom.

        ``z = h / (sin(theta) + y_n cos(theta))`` with ``y_n`` the row's offset from the
        image centre (positive down) over the camera's image distance (DESIGN §4); ``inf``
        where the row looks at or above the horizon.

        Parameters
        ----------
        camera : int, optional
            Whose focal length (focus breathing) maps rows to angles; default the middle
            camera (on the robot's axis).

        Returns
        -------
        z : (height_px,) ndarray of float64, m
        """
        cam = self.n_cameras // 2 if camera is None else self._camera(camera)
        v = np.arange(self.height_px, dtype=np.float64) + 0.5
        return self._floor_z(v, cam)

    def floor_prediction(self, *, base_blur_px: float = 0.5) -> FloorPrediction:
        """Predict what a bare, textured floor reads in each depth-map row.

        The model (deterministic, no random numbers): every image row sees the floor at
        one axial depth (:meth:`floor_depth_m`, per camera with its own focus breathing),
        hence one blur per camera, a pillbox of diameter :meth:`blur_px` (optical transfer
        function ``2 J1(pi c rho) / (pi c rho)``) followed by a ``base_blur_px`` Gaussian
        (lens, pixel and analog bandwidth, DESIGN §5). The texture is a scale-invariant
        Gaussian random texture (amplitude spectrum ~ ``1/|k|``, band-limited at the pixel
        Nyquist frequency), whose image has the same statistics at every distance, so a
        row's expected sharpness depends on its blur alone: the expected SAD per pixel,
        computed exactly from the spectrum and normalised to 1 in focus. A region's
        sharpness is the sum over its image rows (what the ``sad`` measure sums); its
        label is the sharpest camera (``n - 1`` nearest ... 0 farthest) and its margin
        the ratio of the best sum to the runner-up's, as in :func:`focusnav.depth_map`.

        Rows where the middle camera sees no floor (at or above the horizon) get label
        -1 (UNKNOWN: the floor cannot say) and a NaN margin; rows partly above it are
        judged on the image rows that see the floor.

        Parameters
        ----------
        base_blur_px : float, px
            Standard deviation of the Gaussian added to every camera's blur.

        Returns
        -------
        FloorPrediction
        """
        try:
            base = float(base_blur_px)
        except (TypeError, ValueError):
            raise ConfigError(f"base_blur_px: expected pixels, got {base_blur_px!r}") from None
        if not math.isfinite(base) or base < 0:
            raise ConfigError(f"base_blur_px: expected a finite number >= 0, got {base_blur_px!r}")
        rows = self.grid[0]
        H = self.height_px
        edges = [r * H // rows for r in range(rows + 1)]
        n = self.n_cameras
        sharp = np.zeros((n, rows), dtype=np.float64)
        v = np.arange(H, dtype=np.float64) + 0.5
        table_b, table_s = _sad_table(base)
        for i in range(n):
            z = self._floor_z(v, i)
            seen = np.isfinite(z)
            s = np.interp(self.blur_px(z, i), table_b, table_s)
            s[~seen] = 0.0
            sharp[i] = np.add.reduceat(s, edges[:-1])
        mid = n // 2
        z_mid_centres = self._floor_z(v, mid)
        counts = np.add.reduceat(np.isfinite(z_mid_centres).astype(np.float64), edges[:-1])
        visible = counts > 0
        order = np.sort(sharp, axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            mean_sharp = np.where(visible, sharp / np.maximum(counts, 1.0), np.nan)
            margin = np.where(visible, order[-1] / order[-2], np.nan)
        labels = np.where(visible, (n - 1) - np.argmax(sharp, axis=0), -1).astype(np.int8)
        # Depth range of each row through the middle camera, from its pixel edges.
        z_edges = self._floor_z(np.asarray(edges, dtype=np.float64), mid)
        depth = np.stack([z_edges[1:], z_edges[:-1]], axis=1)  # (near = bottom, far = top)
        depth[~visible] = np.inf
        cross = self.crossovers_m()
        ambiguous = np.array(
            [visible[r] and any(depth[r, 0] < c < depth[r, 1] for c in cross) for r in range(rows)],
            dtype=np.bool_,
        )
        return FloorPrediction(
            crossovers_m=tuple(cross),
            image_rows=tuple((edges[r], edges[r + 1]) for r in range(rows)),
            depth_m=depth,
            labels=labels,
            margin=margin,
            sharpness=mean_sharp,
            ambiguous=ambiguous,
        )

    def floor_labels(self) -> tuple[int, ...]:
        """Predicted bare-floor label per depth-map row, top to bottom (see
        :meth:`floor_prediction`; -1 where the row sees no floor)."""
        return tuple(int(x) for x in self.floor_prediction().labels)

    def boundary_height_m(self) -> float:
        """Camera height putting the medium/far crossover exactly on the row boundary
        above the bottom two rows (the paper's pattern with the most margin on both
        sides; 0.823 m for the paper's rig at 35 degrees). Through the middle camera.

        Raises
        ------
        ConfigError
            When that boundary looks at or above the horizon, or the grid has fewer than
            three rows (no such boundary).
        """
        rows = self.grid[0]
        if rows < 3:
            raise ConfigError(f"Rig.grid: the paper's pattern needs >= 3 rows, got {self.grid}")
        v = float((rows - 2) * self.height_px // rows)
        denom = self._floor_denominator(np.array([v]), self.n_cameras // 2)[0]
        if denom <= 0:
            raise ConfigError(
                f"Rig.pitch_deg: at {self.pitch_deg} degrees the row boundary above the bottom "
                "two rows does not see the floor"
            )
        return float(self.crossovers_m()[-1] * denom)

    def height_range_m(
        self, *, pattern: Sequence[int] | None = None, min_margin: float = 1.0
    ) -> tuple[float, float] | None:
        """Camera heights (at this pitch) whose bare floor reads ``pattern``.

        Parameters
        ----------
        pattern : sequence of int, optional
            Labels per row, top to bottom; default :meth:`paper_pattern` (FFF/MM).
        min_margin : float
            Also require every row's predicted margin to be at least this (``1.03`` is
            :func:`focusnav.depth_map`'s default threshold for UNKNOWN).

        Returns
        -------
        (low, high) : tuple of float, m, or None
            The interval (to 1e-6 m) of heights in [0.01, 20] m, or ``None`` if none gives
            the pattern. For the paper's rig at 35 degrees: about (0.764, 0.883).
        """
        return self._pattern_range("height_m", pattern, min_margin)

    def pitch_range_deg(
        self, *, pattern: Sequence[int] | None = None, min_margin: float = 1.0
    ) -> tuple[float, float] | None:
        """Downward pitches (at this height) whose bare floor reads ``pattern``.

        Like :meth:`height_range_m`; pitches in (-89.9, 89.9) degrees. For the paper's
        rig at 0.70 m: about (25.3, 31.7) degrees.
        """
        return self._pattern_range("pitch_deg", pattern, min_margin)

    # --------------------------------------------------------------- private
    def _camera(self, camera: int) -> int:
        if isinstance(camera, bool) or not isinstance(camera, int | np.integer):
            raise ConfigError(f"camera: expected an integer index, got {camera!r}")
        if not 0 <= camera < self.n_cameras:
            raise ConfigError(f"camera: expected 0..{self.n_cameras - 1}, got {camera}")
        return int(camera)

    def _floor_denominator(self, v: NDArray[np.float64], camera: int) -> NDArray[np.float64]:
        """``sin(theta) + y_n cos(theta)`` at image row coordinate ``v`` (0 = top edge)."""
        # square pixels, as the renderer's cameras have (pixel_pitch_m): an image whose
        # aspect ratio is not the sensor's is a crop of it, not a squeezed image
        y_n = (v - self.height_px / 2.0) * self.pixel_pitch_m / self.image_distance_m(camera)
        th = self.pitch_rad
        return np.asarray(math.sin(th) + y_n * math.cos(th), dtype=np.float64)

    def _floor_z(self, v: NDArray[np.float64], camera: int) -> NDArray[np.float64]:
        d = self._floor_denominator(v, camera)
        with np.errstate(divide="ignore"):
            return np.where(d > 0, self.height_m / np.where(d > 0, d, 1.0), np.inf)

    def _pattern_range(
        self, name: str, pattern: Sequence[int] | None, min_margin: float
    ) -> tuple[float, float] | None:
        rows = self.grid[0]
        bad_pattern = ConfigError(
            f"pattern: expected {rows} integer labels in 0..{self.n_cameras - 1} (top to "
            f"bottom), got {pattern!r}"
        )
        if pattern is None:
            want = self.paper_pattern()
        elif isinstance(pattern, str | bytes) or not isinstance(pattern, Sequence | np.ndarray):
            raise bad_pattern
        elif not all(
            isinstance(x, int | np.integer) and not isinstance(x, bool | np.bool_) for x in pattern
        ):
            raise bad_pattern  # 1.7 is no label (int() would make it 1)
        else:
            want = tuple(int(x) for x in pattern)
        if len(want) != rows or any(not 0 <= x < self.n_cameras for x in want):
            raise bad_pattern
        if not is_real(min_margin):
            raise ConfigError(f"min_margin: expected a ratio >= 1, got {min_margin!r}")
        mm = float(min_margin)
        if not (math.isfinite(mm) and mm >= 1.0):
            raise ConfigError(f"min_margin: expected a ratio >= 1, got {min_margin!r}")
        target = np.array(want, dtype=np.int8)

        def ok(x: float) -> bool:
            p = self.with_updates(**{name: x}).floor_prediction()
            return bool(np.array_equal(p.labels, target) and np.all(p.margin >= mm))

        if name == "height_m":
            grid = np.geomspace(0.01, 20.0, 700)
            tol = 1e-6
        else:
            grid = np.linspace(-89.9, 89.9, 900)
            tol = 1e-5
        hits = np.array([ok(float(x)) for x in grid])
        if not hits.any():
            return None
        # The longest run of hits (the floor's labels move monotonically with both
        # parameters, so there is one run unless min_margin splits it).
        best, start = (0, 0), None
        for k, hit in enumerate([*hits.tolist(), False]):
            if hit and start is None:
                start = k
            elif not hit and start is not None:
                if k - start > best[1] - best[0]:
                    best = (start, k)
                start = None
        i0, i1 = best[0], best[1] - 1

        def edge(inside: float, outside: float | None, limit: float) -> float:
            if outside is None:
                return limit
            a, b = inside, outside
            while abs(b - a) > tol:
                m = 0.5 * (a + b)
                if ok(m):
                    a = m
                else:
                    b = m
            return a

        lo = edge(float(grid[i0]), float(grid[i0 - 1]) if i0 > 0 else None, float(grid[0]))
        hi = edge(
            float(grid[i1]),
            float(grid[i1 + 1]) if i1 + 1 < len(grid) else None,
            float(grid[-1]),
        )
        return (lo, hi)

    # ------------------------------------------------------------- overrides
    def with_updates(self, **changes: Any) -> Rig:
        """A copy with fields changed; unknown names raise with a did-you-mean."""
        known = {f.name for f in fields(self)}
        for k in changes:
            if k not in known:
                raise ConfigError(f"Rig has no parameter {k!r}{did_you_mean(k, known)}")
        return replace(self, **changes)
