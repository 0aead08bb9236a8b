"""A sonar controller "of the same spirit" as the paper's: same bins, same velocity law.

The comparison between depth from focus and sonar should isolate the sensor, so the
sonar ring's readings are turned into the very label grid the paper's controller reads
and the unmodified :class:`focusnav.PaperController` decides.

The translation (documented choice):

- **Columns.** Column ``c`` of the grid looks along the middle camera's azimuth of its
  centre, ``atan(((W/2) - (c + 1/2) W/cols) / f)`` (column 0 = image left = robot's left,
  positive azimuth). Its range is the smallest reading of the transducers whose cone
  contains that azimuth (with 22.5 degree spacing and 25 degree cones every azimuth is
  covered by one or two). The sonar therefore sees the same field of view as the cameras.
- **Bins.** The same crossovers as the cameras (``Rig.crossovers_m()``, 0.569 m and
  1.332 m for the paper's rig): ``close`` below the first, ``medium`` below the second,
  else ``far``; for ``n`` cameras, label ``n - 1 - (number of crossovers <= range)``.
  The range is the sonar's, i.e. measured horizontally from the transducer face on the
  robot's perimeter ("along the floor from the robot's front"); the cameras measure axial
  depth from lenses 0.09 m behind that front and pitched down, so the bins agree to within
  about a decimetre for upright obstacles.
- **Rows.** A column is filled as the cameras would see an upright obstacle at that range
  standing on an intact floor: the upper rows carry the column's label, the bottom
  ``floor_rows`` rows carry ``max(label, floor_label)`` (the floor reads ``medium`` there in
  the paper's set-up). A sonar has no notion of the floor, so the grid always claims an
  intact one: the dropoff rule can never fire. That is the sensor's blind spot, not a
  choice of this controller; ``focusnav sim --sensor sonar`` shows its consequence.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, InputError
from focusnav.control._command import Command
from focusnav.rig import Rig
from focusnav.sim.sonar import SonarReading, SonarRing

__all__ = ["LabelController", "SonarController", "column_azimuths_rad", "quantise_depth"]


class LabelController(Protocol):
    """Anything that turns a label grid into a command (e.g. ``PaperController``)."""

    def step(self, labels: NDArray[np.int8]) -> Command: ...


def column_azimuths_rad(rig: Rig) -> NDArray[np.float64]:
    """Azimuth of each depth-map column's centre for the rig's middle camera.

    Returns
    -------
    (cols,) ndarray, rad
        Positive to the left (REP-103); column 0 is the image's left.
    """
    cols = rig.grid[1]
    w = rig.width_px
    f = rig.focal_px(rig.n_cameras // 2)
    u = w / 2 - (np.arange(cols) + 0.5) * w / cols
    return np.arctan2(u, f)


def quantise_depth(depth_m: NDArray[np.float64], crossovers_m: list[float]) -> NDArray[np.int8]:
    """Depth to the paper's labels: ``n - 1`` (closest) ... 0 (far) with ``n - 1`` crossovers.

    A depth exactly at a crossover goes to the farther bin; ``inf`` (nothing there) is far.

    Examples
    --------
    >>> quantise_depth(np.array([0.3, 0.569, 1.0, 1.332, np.inf]), [0.569, 1.332]).tolist()
    [2, 1, 1, 0, 0]
    """
    d = np.asarray(depth_m, dtype=np.float64)
    if np.isnan(d).any():
        raise InputError("depth_m: expected no NaN (use inf for 'nothing there')")
    c = np.asarray(crossovers_m, dtype=np.float64)
    return (len(c) - np.searchsorted(c, d, side="right")).astype(np.int8)


class SonarController:
    """The paper's controller driven by a sonar ring instead of depth from focus.

    Parameters
    ----------
    controller : LabelController, optional
        The label-grid controller to drive; a fresh ``focusnav.PaperController()`` by
        default.
    rig : Rig
        Supplies the grid shape, the crossovers and the columns' azimuths.
    ring : SonarRing
        The ring whose readings :meth:`step` receives.
    floor_rows : int
        Bottom rows that see the floor (the paper: 2).
    floor_label : int
        Label the intact floor gives those rows (the paper: 1, medium).

    Examples
    --------
    >>> import numpy as np
    >>> from focusnav.sim.sonar import SonarReading, SonarRing
    >>> ring = SonarRing()
    >>> ranges = np.full(16, 10.0)
    >>> ranges[1] = 0.3  # something close, 22.5 degrees to the left
    >>> echo = ranges < 10.0
    >>> ctl = SonarController(ring=ring)
    >>> ctl.labels(SonarReading(ranges, echo, ring.azimuth_rad))[0].tolist()
    [2, 2, 0, 0, 0, 0, 0, 0]
    >>> ctl.step(SonarReading(ranges, echo, ring.azimuth_rad)).omega < 0  # turn right
    True
    """

    def __init__(
        self,
        *,
        controller: LabelController | None = None,
        rig: Rig | None = None,
        ring: SonarRing | None = None,
        floor_rows: int = 2,
        floor_label: int = 1,
    ) -> None:
        self.rig = rig if rig is not None else Rig()
        self.ring = ring if ring is not None else SonarRing()
        rows = self.rig.grid[0]
        if not (isinstance(floor_rows, int) and 0 <= floor_rows <= rows):
            raise ConfigError(f"floor_rows: expected an integer in [0, {rows}], got {floor_rows!r}")
        top = self.rig.n_cameras - 1
        if not (isinstance(floor_label, int) and 0 <= floor_label <= top):
            raise ConfigError(
                f"floor_label: expected an integer in [0, {top}], got {floor_label!r}"
            )
        self.floor_rows = floor_rows
        self.floor_label = floor_label
        if controller is None:
            import focusnav

            controller = focusnav.PaperController()
        self.controller = controller
        az = column_azimuths_rad(self.rig)
        half = math.radians(self.ring.beam_deg) / 2
        diff = (az[:, None] - self.ring.azimuth_rad[None, :] + math.pi) % (2 * math.pi) - math.pi
        self._members = np.abs(diff) <= half + 1e-12  # (cols, n) column sees transducer
        empty = ~self._members.any(axis=1)
        if empty.any():
            raise ConfigError(
                f"ring: columns {np.flatnonzero(empty).tolist()} fall between transducer "
                f"cones (spacing {360 / self.ring.n:.1f} deg, beam {self.ring.beam_deg} deg)"
            )

    def column_ranges_m(self, reading: SonarReading) -> NDArray[np.float64]:
        """Range seen by each column: the nearest reading of the cones covering it, (cols,) m."""
        r = np.asarray(reading.ranges_m, dtype=np.float64)
        if r.shape != (self.ring.n,):
            raise InputError(f"reading.ranges_m: expected shape ({self.ring.n},), got {r.shape}")
        # No echo means "nothing within range": far.
        r = np.where(np.asarray(reading.echo, dtype=bool), r, np.inf)
        return np.where(self._members, r[None, :], np.inf).min(axis=1)

    def labels(self, reading: SonarReading) -> NDArray[np.int8]:
        """The equivalent label grid, (rows, cols) int8 (row 0 = top)."""
        level = quantise_depth(self.column_ranges_m(reading), self.rig.crossovers_m())
        rows = self.rig.grid[0]
        grid = np.repeat(level[None, :], rows, axis=0)
        if self.floor_rows:
            grid[rows - self.floor_rows :] = np.maximum(
                grid[rows - self.floor_rows :], self.floor_label
            )
        return grid.astype(np.int8)

    def step(self, reading: SonarReading) -> Command:
        """One control cycle: readings -> label grid -> the paper's law."""
        return self.controller.step(self.labels(reading))
