"""Calibration from footage of clear floor, and the ``rig.toml`` file that holds it.

A clip of bare floor teaches two things the optics alone cannot: the per-camera gain and
offset (the largest threat to the focus measure, DESIGN §3) and the label pattern the floor
actually gives on this rig (which rows read medium, with what margins). The safety
monitor's floor self-test and run-time floor check compare against that pattern; replay,
live and depth apply the normalisation.

File format (TOML, written by :func:`save_calibration`)::

    format = "focusnav-calibration"
    version = 1
    source = "floor.avi"
    frames = 40

    [rig]                      # hints: how the footage was taken
    n_cameras = 3
    grid = [5, 8]
    measure = "sad"
    width_px = 640
    height_px = 480

    [normalisation]            # I' = gain * I + offset, per camera, nearest first
    gain = [1.02, 1.0, 0.98]
    offset = [-0.4, 0.0, 0.5]  # DN

    [floor]
    labels = [0, 0, 0, 1, 1]           # expected label per row, top to bottom
    cells = [[0, 0, ...], ...]         # modal label per cell (rows x cols)
    row_margin = [1.21, ...]           # median winner/runner-up sharpness ratio per row
    row_min_margin = [1.08, ...]       # 5th percentile per row
    row_stability = [1.0, ...]         # how often cells keep their label over the clip
    row_agreement = [1.0, ...]         # fraction of the row's cells reading the row label
"""

from __future__ import annotations

import itertools
import math
import os
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from focusnav._util import ConfigError, InputError, check_grid, did_you_mean

__all__ = [
    "Calibration",
    "CalibrationRefused",
    "calibrate_floor",
    "check_footage_size",
    "load_calibration",
    "save_calibration",
]

FORMAT = "focusnav-calibration"
_TOP_KEYS = {"format", "version", "source", "frames", "rig", "normalisation", "floor"}
_RIG_KEYS = {"n_cameras", "grid", "measure", "width_px", "height_px"}
_NORM_KEYS = {"gain", "offset"}
_FLOOR_KEYS = {
    "labels",
    "cells",
    "row_margin",
    "row_min_margin",
    "row_stability",
    "row_agreement",
}


class CalibrationRefused(InputError):
    """The footage does not give a usable floor calibration; ``reasons`` says why."""

    def __init__(self, reasons: Sequence[str], calibration: Calibration) -> None:
        self.reasons = list(reasons)
        self.calibration = calibration
        super().__init__("the floor does not separate: " + "; ".join(self.reasons))


@dataclass(frozen=True, eq=False)
class Calibration:
    """A rig calibration learned from clear-floor footage.

    Attributes
    ----------
    normalisation : GainNormalisation or None
        Per-camera gain correction (None: not fitted).
    floor_labels : tuple of int
        Expected floor label per grid row, top to bottom (what
        ``SafetyMonitor(expected_floor=...)`` takes).
    floor_cells : (rows, cols) ndarray of int8
        Modal label of each cell over the clip.
    row_margin, row_min_margin : (rows,) ndarray of float64
        Median and 5th-percentile winner/runner-up sharpness ratio per row (>= 1).
    row_stability : (rows,) ndarray of float64
        Fraction of (frame, cell) readings of the row equal to the cell's modal label
        (stability over time).
    row_agreement : (rows,) ndarray of float64
        Fraction of the row's cells whose modal label is the row's label (uniformity).
    n_cameras : int
    grid : (int, int)
    measure : str
    width_px, height_px : int
        Image size of the footage, pixels.
    frames : int
        Stacks used.
    source : str
        Where the footage came from (for the record).
    """

    normalisation: Any
    floor_labels: tuple[int, ...]
    floor_cells: np.ndarray
    row_margin: np.ndarray
    row_min_margin: np.ndarray
    row_stability: np.ndarray
    row_agreement: np.ndarray
    n_cameras: int
    grid: tuple[int, int]
    measure: str
    width_px: int
    height_px: int
    frames: int
    source: str = ""
    notes: list[str] = field(default_factory=list)

    def rig(self, base: Any = None) -> Any:
        """``base`` (default ``focusnav.Rig()``) with this calibration's grid.

        Raises
        ------
        ConfigError
            When the rig has a different number of cameras than the footage.
        """
        from focusnav.rig import Rig

        rig = Rig() if base is None else base
        if rig.n_cameras != self.n_cameras:
            raise ConfigError(
                f"calibration: made for {self.n_cameras} cameras, but the rig has "
                f"{rig.n_cameras} (focus_m={rig.focus_m})"
            )
        return rig.with_updates(grid=self.grid)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the footage, pixels."""
        return (int(self.width_px), int(self.height_px))

    def monitor(self, config: Any = None, *, rig: Any = None) -> Any:
        """A :class:`focusnav.SafetyMonitor` whose floor checks expect ``floor_labels``."""
        from focusnav.safety import SafetyConfig, SafetyMonitor

        return SafetyMonitor(
            SafetyConfig() if config is None else config,
            rig=self.rig(rig),
            grid=self.grid,
            expected_floor=self.floor_labels,
        )

    def report(self) -> dict[str, Any]:
        """JSON-able summary: floor labels, margins, stability, gains."""
        norm = self.normalisation
        return {
            "frames": self.frames,
            "n_cameras": self.n_cameras,
            "grid": list(self.grid),
            "measure": self.measure,
            "floor_labels": list(self.floor_labels),
            "row_margin": [_r(x) for x in self.row_margin],
            "row_min_margin": [_r(x) for x in self.row_min_margin],
            "row_stability": [_r(x) for x in self.row_stability],
            "row_agreement": [_r(x) for x in self.row_agreement],
            "gain": None if norm is None else [_r(x) for x in norm.gain],
            "offset": None if norm is None else [_r(x) for x in norm.offset],
        }


def check_footage_size(size: tuple[int, int], images: Any, *, what: str = "the footage") -> None:
    """Refuse images whose size is not ``size`` = (width, height) of a calibration's footage.

    Parameters
    ----------
    size : (int, int), px
        ``Calibration.size``.
    images : (..., H, W) ndarray
        A stack or a frame.
    what : str
        Name of the footage in the message.

    Raises
    ------
    ConfigError
        When the sizes differ, naming both.
    """
    shape = np.shape(images)
    if len(shape) < 2:
        raise InputError(f"{what}: expected (..., H, W) images, got shape {shape}")
    h, w = int(shape[-2]), int(shape[-1])
    if (w, h) != (int(size[0]), int(size[1])):
        raise ConfigError(
            f"calibration: made from {size[0]}x{size[1]} px footage (rig.width_px, "
            f"rig.height_px), but {what} is {w}x{h} px; calibrate this camera setup "
            "(focusnav calibrate) or give footage of the calibrated size"
        )


def _r(x: float) -> float | None:
    return round(float(x), 4) if math.isfinite(float(x)) else None


def calibrate_floor(
    stacks: Iterable[np.ndarray],
    *,
    grid: tuple[int, int] = (5, 8),
    measure: str = "sad",
    fit_gain: bool = True,
    min_frames: int = 3,
    min_margin: float = 1.05,
    min_stability: float = 0.9,
    min_agreement: float = 0.8,
    floor_rows: int = 2,
    source: str = "",
    depth_options: Mapping[str, Any] | None = None,
    min_gain_correlation: float = 0.99,
) -> Calibration:
    """Learn the gain normalisation and the floor's label pattern from a clear-floor clip.

    Parameters
    ----------
    stacks : iterable of (n, H, W) ndarray
        Stacks of bare floor (nearest focus first): ideally the robot driving or turning
        slowly over it, so the clip samples different patches of floor.
    grid : (rows, cols)
    measure : str
        Focus measure (as for :func:`focusnav.depth_map`).
    fit_gain : bool
        Fit :class:`focusnav.GainNormalisation` (on by default; the fit needs some brightness
        variation in the clip).
    min_frames : int
        Fewest stacks accepted.
    min_margin : float
        Every row's median winner/runner-up ratio must reach this (>= 1).
    min_stability : float
        Every cell must read its usual (modal) label in at least this fraction of the
        frames (0..1): the pattern must be stable over time.
    min_agreement : float
        The bottom ``floor_rows`` rows' cells must read their row's label at least this
        often (0..1; the safety monitor's self-test asks 0.8 of them).
    floor_rows : int
        Rows the safety monitor's floor checks judge (the paper's bottom two).
    source : str
        Recorded in the file.
    depth_options : mapping, optional
        Further options of :func:`focusnav.depth_map`.
    min_gain_correlation : float
        The gain fit (:meth:`focusnav.GainNormalisation.fit`, its ``min_correlation``)
        regresses camera 0's 32 px block means on each camera's and is refused when they
        correlate less than this (0..1). Block means agree across cameras only where the
        scene has broad areas of different brightness; on a uniform floor what varies from
        block to block is texture, which defocus blurs differently in each camera, and the
        slope shrinks by about the correlation (0.84 gives a 16 % gain error).

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationRefused
        When the floor does not separate: a row unknown/invalid, below ``min_margin``,
        unstable across frames, no row reading medium (n >= 3), or a pattern that does not
        get nearer towards the bottom of the image (not a floor). ``.reasons`` lists them,
        ``.calibration`` holds what was measured.
    InputError
        Too few stacks, inconsistent shapes, or a failed or undetermined gain fit.
    """
    from focusnav.perception import GainNormalisation, depth_map

    if not (isinstance(min_margin, int | float) and min_margin >= 1):
        raise InputError(f"min_margin: expected a ratio >= 1, got {min_margin!r}")
    if not (isinstance(min_stability, int | float) and 0 <= min_stability <= 1):
        raise InputError(f"min_stability: expected a fraction 0..1, got {min_stability!r}")
    if not (isinstance(min_agreement, int | float) and 0 <= min_agreement <= 1):
        raise InputError(f"min_agreement: expected a fraction 0..1, got {min_agreement!r}")
    for name, value in (("min_frames", min_frames), ("floor_rows", floor_rows)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise InputError(f"{name}: expected an integer >= 1, got {value!r}")
    grid = check_grid(grid, "grid")
    if floor_rows > grid[0]:
        raise InputError(f"floor_rows: {floor_rows} is more than the grid's {grid[0]} rows")
    # a source's Stack objects (focusnav.io sources yield them) stand for their images
    frames = [np.asarray(getattr(s, "images", s)) for s in stacks]
    if len(frames) < min_frames:
        raise InputError(
            f"calibration clip: expected at least {min_frames} stacks, got {len(frames)}"
        )
    shape = frames[0].shape
    if len(shape) != 3 or shape[0] < 2:
        raise InputError(f"calibration clip: expected (n, H, W) stacks with n >= 2, got {shape}")
    for k, f in enumerate(frames):
        if f.shape != shape:
            raise InputError(f"calibration clip: stack {k} is {f.shape}, stack 0 is {shape}")
    n = shape[0]
    norm = None
    if fit_gain:
        try:
            norm = GainNormalisation.fit(frames, min_correlation=min_gain_correlation)
        except InputError as exc:
            raise InputError(
                f"gain normalisation: {exc} (or calibrate without a gain fit: "
                "focusnav calibrate --no-gain, fit_gain=False)"
            ) from None
    opts = dict(depth_options or {})
    maps = [depth_map(f, grid=grid, measure=measure, normalisation=norm, **opts) for f in frames]
    labels = np.stack([np.asarray(m.labels) for m in maps]).astype(np.int16)  # (k, rows, cols)
    margins = np.stack([np.asarray(m.margin, dtype=np.float64) for m in maps])
    rows, cols = labels.shape[1:]

    cells = np.empty((rows, cols), dtype=np.int8)
    for r in range(rows):
        for c in range(cols):
            cells[r, c] = _mode(labels[:, r, c])
    row_labels: list[int] = []
    stability = np.empty(rows)
    agreement = np.empty(rows)
    med = np.empty(rows)
    low = np.empty(rows)
    reasons: list[str] = []
    for r in range(rows):
        lab = _mode(labels[:, r, :].ravel())
        row_labels.append(lab)
        # over time: how often each cell reads its own usual label
        stability[r] = float(np.mean(labels[:, r, :] == cells[r][None, :]))
        # across the row: how many cells usually read the row's label
        agreement[r] = float(np.mean(cells[r] == lab))
        m = margins[:, r, :]
        m = np.minimum(m[~np.isnan(m)], 1e6)
        med[r] = float(np.median(m)) if m.size else float("nan")
        low[r] = float(np.percentile(m, 5)) if m.size else float("nan")
        if lab < 0:
            what = "UNKNOWN" if lab == -1 else "INVALID"
            unknown = float(np.mean(labels[:, r, :] < 0))
            reasons.append(
                f"row {r} reads {what} ({unknown:.0%} of its cells unknown or invalid): "
                "too little texture or unusable pixels"
            )
            continue
        if not med[r] >= min_margin:
            reasons.append(f"row {r} margin {med[r]:.3f} is below {min_margin:g}")
        if stability[r] < min_stability:
            reasons.append(
                f"row {r}: its cells keep their label in only {stability[r]:.0%} of "
                f"{len(frames)} frames (need {min_stability:.0%}): the pattern is unstable"
            )
    bottom = slice(rows - min(floor_rows, rows), rows)
    bottom_agreement = float(np.mean(cells[bottom] == np.asarray(row_labels)[bottom, None]))
    if bottom_agreement < min_agreement:
        reasons.append(
            f"the bottom {floor_rows} rows agree with their row label in only "
            f"{bottom_agreement:.0%} of cells (need {min_agreement:.0%}): the floor check "
            "would fail on this floor"
        )
    good = [x for x in row_labels if x >= 0]
    if len(good) == rows:
        if any(b < a for a, b in itertools.pairwise(row_labels)):
            reasons.append(
                f"row labels {row_labels} do not get nearer towards the bottom of the image: "
                "that is not a floor seen from above"
            )
        if n >= 3 and 1 not in row_labels:
            reasons.append(
                f"no row reads medium (row labels {row_labels}): the dropoff check needs floor "
                "rows in the medium band; change the pitch or height of the cameras"
            )
        elif n == 2 and max(row_labels[bottom]) == 0:
            reasons.append(
                f"the floor rows read far (row labels {row_labels}): nothing reads farther, so "
                "the dropoff check could never see a dropoff; with 2 cameras the floor rows "
                "must read close; change the pitch or height of the cameras"
            )
    cal = Calibration(
        normalisation=norm,
        floor_labels=tuple(int(x) for x in row_labels),
        floor_cells=cells,
        row_margin=med,
        row_min_margin=low,
        row_stability=stability,
        row_agreement=agreement,
        n_cameras=n,
        grid=(int(rows), int(cols)),
        measure=measure,
        width_px=int(shape[2]),
        height_px=int(shape[1]),
        frames=len(frames),
        source=source,
    )
    if reasons:
        raise CalibrationRefused(reasons, cal)
    return cal


def _mode(values: np.ndarray) -> int:
    """Most frequent value; ties go to the smallest (farthest / unknown) one."""
    vals, counts = np.unique(np.asarray(values).ravel(), return_counts=True)
    return int(vals[int(np.argmax(counts))])


def _toml_list(values: Iterable[Any]) -> str:
    out = []
    for v in values:
        if isinstance(v, float | np.floating):
            f = float(v)  # TOML spells the non-finite floats inf, -inf and nan
            out.append(
                repr(f) if math.isfinite(f) else ("nan" if f != f else ("inf" if f > 0 else "-inf"))
            )
        else:
            out.append(str(int(v)))
    return "[" + ", ".join(out) + "]"


def _toml_str(text: str) -> str:
    """A TOML basic string: backslash, quote and every control character escaped."""
    out = []
    for ch in text:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def save_calibration(cal: Calibration, path: str | Path) -> Path:
    """Write ``cal`` as TOML (format in the module docstring); returns the path.

    Raises
    ------
    InputError
        ``cal`` is no :class:`Calibration`, or ``path`` is no file path or cannot be written.
    """
    if not isinstance(cal, Calibration):
        raise InputError(f"cal: expected a Calibration, got {type(cal).__name__}")
    if not isinstance(path, str | os.PathLike):
        raise InputError(f"path: expected a file path for the calibration, got {path!r}")
    p = Path(path)
    if p.is_dir():
        raise InputError(f"calibration {str(p)!r}: is a folder; give a file name (e.g. cal.toml)")
    lines = [
        "# focusnav calibration, written by `focusnav calibrate` (see focusnav.io.calibration)",
        f"format = {_toml_str(FORMAT)}",
        "version = 1",
        f"source = {_toml_str(cal.source)}",
        f"frames = {cal.frames}",
        "",
        "[rig]",
        f"n_cameras = {cal.n_cameras}",
        f"grid = {_toml_list(cal.grid)}",
        f"measure = {_toml_str(cal.measure)}",
        f"width_px = {cal.width_px}",
        f"height_px = {cal.height_px}",
    ]
    if cal.normalisation is not None:
        lines += [
            "",
            "[normalisation]  # I' = gain * I + offset, per camera, nearest focus first",
            f"gain = {_toml_list(cal.normalisation.gain)}",
            f"offset = {_toml_list(cal.normalisation.offset)}",
        ]
    lines += [
        "",
        "[floor]",
        f"labels = {_toml_list(cal.floor_labels)}  # expected label per row, top to bottom",
        "cells = [",
        *[f"    {_toml_list(row)}," for row in cal.floor_cells],
        "]",
        f"row_margin = {_toml_list(cal.row_margin)}",
        f"row_min_margin = {_toml_list(cal.row_min_margin)}",
        f"row_stability = {_toml_list(cal.row_stability)}",
        f"row_agreement = {_toml_list(cal.row_agreement)}",
        "",
    ]
    try:
        p.write_text("\n".join(lines), encoding="utf-8")
    except OSError as exc:
        raise InputError(
            f"calibration {str(p)!r}: cannot write it ({exc.strerror or exc})"
        ) from None
    return p


def _keys(table: Any, allowed: set[str], where: str, path: Path) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: [{where}] must be a table")
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{path}: unknown key {where}.{key}{did_you_mean(key, allowed)}")
    return table


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration written by :func:`save_calibration` (``focusnav calibrate``).

    Returns
    -------
    Calibration
        With ``.normalisation`` (GainNormalisation or None) and ``.floor_labels``.

    Raises
    ------
    InputError
        Missing or unreadable file.
    ConfigError
        Not a focusnav calibration, unknown keys (with did-you-mean), bad values.
    """
    from focusnav.perception import MEASURES, GainNormalisation

    if not isinstance(path, str | os.PathLike):
        raise InputError(f"calibration: expected a file path, got {path!r}")
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"calibration: no such file {str(p)!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"calibration {str(p)!r}: cannot read it: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    if data.get("format") != FORMAT:
        raise ConfigError(f"{p}: not a focusnav calibration (expected format = {FORMAT!r})")
    _keys(data, _TOP_KEYS, "top level", p)
    if data.get("version") != 1:
        raise ConfigError(f"{p}: unsupported calibration version {data.get('version')!r}")
    for name in ("rig", "floor"):
        if name not in data:
            raise ConfigError(f"{p}: missing the [{name}] table")
    rig = _keys(data["rig"], _RIG_KEYS, "rig", p)
    floor = _keys(data["floor"], _FLOOR_KEYS, "floor", p)

    def whole(value: Any, name: str, least: int) -> int:
        # an integer as the file wrote it: 3.5 cameras or a label of 1.9 is a damaged file
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ConfigError(f"{p}: {name}: expected an integer >= {least}, got {value!r}")
        return value

    try:
        n = whole(rig["n_cameras"], "rig.n_cameras", 2)
        grid_l = [whole(x, "rig.grid", 1) for x in rig["grid"]]
        measure = str(rig["measure"])
        width = whole(rig["width_px"], "rig.width_px", 1)
        height = whole(rig["height_px"], "rig.height_px", 1)
        labels = tuple(whole(x, "floor.labels", 0) for x in floor["labels"])
        cell_rows = floor["cells"]
        if not isinstance(cell_rows, list) or not all(isinstance(r, list) for r in cell_rows):
            raise ConfigError(f"{p}: floor.cells: expected a list of rows, got {cell_rows!r}")
        for row in cell_rows:
            for x in row:
                if isinstance(x, bool) or not isinstance(x, int) or not -2 <= x < n:
                    raise ConfigError(
                        f"{p}: floor.cells: expected labels -2..{n - 1} (UNKNOWN -1, INVALID "
                        f"-2), got {x!r}"
                    )
        cells = np.asarray(cell_rows, dtype=np.int8)
        frames = whole(data.get("frames", 0), "frames", 0)
        row_margin = np.asarray(floor["row_margin"], dtype=np.float64)
        row_min = np.asarray(floor["row_min_margin"], dtype=np.float64)
        row_stab = np.asarray(floor["row_stability"], dtype=np.float64)
        row_agree = np.asarray(floor["row_agreement"], dtype=np.float64)
    except KeyError as exc:
        raise ConfigError(f"{p}: missing key {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{p}: bad value: {exc}") from None
    if len(grid_l) != 2 or min(grid_l) < 1:
        raise ConfigError(f"{p}: rig.grid must be [rows, cols] >= 1, got {rig['grid']!r}")
    grid = (grid_l[0], grid_l[1])
    if measure not in MEASURES:
        raise ConfigError(f"{p}: rig.measure {measure!r} unknown{did_you_mean(measure, MEASURES)}")
    if n < 2:
        raise ConfigError(f"{p}: rig.n_cameras must be >= 2, got {n}")
    if len(labels) != grid[0] or any(not 0 <= x < n for x in labels):
        raise ConfigError(
            f"{p}: floor.labels must be {grid[0]} labels in 0..{n - 1}, got {list(labels)}"
        )
    if cells.shape != grid:
        raise ConfigError(f"{p}: floor.cells must be {grid[0]} x {grid[1]}, got {cells.shape}")
    for name, arr in (
        ("row_margin", row_margin),
        ("row_min_margin", row_min),
        ("row_stability", row_stab),
        ("row_agreement", row_agree),
    ):
        if arr.shape != (grid[0],):
            raise ConfigError(f"{p}: floor.{name} must have {grid[0]} values, got {arr.shape}")
    norm = None
    if "normalisation" in data:
        table = _keys(data["normalisation"], _NORM_KEYS, "normalisation", p)
        try:
            norm = GainNormalisation(gain=table["gain"], offset=table["offset"])
        except KeyError as exc:
            raise ConfigError(f"{p}: missing key normalisation.{exc.args[0]}") from None
        except ConfigError as exc:
            raise ConfigError(f"{p}: {exc}") from None
        if norm.n_cameras != n:
            raise ConfigError(
                f"{p}: normalisation has {norm.n_cameras} cameras, rig.n_cameras is {n}"
            )
    return Calibration(
        normalisation=norm,
        floor_labels=labels,
        floor_cells=cells,
        row_margin=row_margin,
        row_min_margin=row_min,
        row_stability=row_stab,
        row_agreement=row_agree,
        n_cameras=n,
        grid=grid,
        measure=measure,
        width_px=width,
        height_px=height,
        frames=frames,
        source=str(data.get("source", "")),
    )
