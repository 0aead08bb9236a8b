"""``depth_map``: a focal stack in, a coarse depth map out (the paper's vision module)."""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from focusnav._util import (
    ConfigError,
    FocusnavError,
    InputError,
    did_you_mean,
    is_real,
    looks_like_colour_frame,
    split_rgb_hint,
)
from focusnav.perception import _measures
from focusnav.perception._measures import MEASURES

if TYPE_CHECKING:
    from focusnav.perception._normalise import GainNormalisation

__all__ = ["INVALID", "MEASURES", "UNKNOWN", "DepthMap", "depth_map"]

#: Label of a cell whose depth cannot be judged (too little texture or too small a margin).
UNKNOWN: int = -1
#: Label of a cell whose input is unusable (non-finite, saturated or dark pixels).
INVALID: int = -2

#: Supported pixel types.
_DTYPES = (np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.float32), np.dtype(np.float64))
_MIN_REGION = 3  # pixels per region side: every measure then has at least one term

_DEFAULTS: dict[str, Any] = {
    "noise_sigma": 1.0,
    "min_margin": 1.03,
    "saturation_level": None,
    "dark_level": None,
    "max_clipped_fraction": 0.5,
}


@dataclass(frozen=True, eq=False)
class DepthMap:
    """A coarse depth map: one label per grid cell, with the evidence behind it.

    Attributes
    ----------
    labels : (rows, cols) ndarray of int8
        ``n - 1`` where the nearest-focused image is sharpest ... ``0`` where the farthest is
        (for ``n = 3``: 2 close, 1 medium, 0 far, as in the paper); :data:`UNKNOWN` (-1) for
        too little texture or too small a margin; :data:`INVALID` (-2) for unusable input.
        Row 0 is the top of the image, column 0 its left.
    sharpness : (n, rows, cols) ndarray of float64
        Region sharpness of each image (nearest focus first), in the measure's units.
    margin : (rows, cols) ndarray of float64
        Winner over runner-up sharpness (>= 1; ``inf`` if the runner-up is 0); ``nan`` where
        the cell is INVALID, or where no image has any sharpness (a textureless UNKNOWN cell).
    measure : str
        Focus measure used.
    grid : (int, int)
        ``(rows, cols)``.

    The arrays are read-only (a map built by hand holds read-only copies of the arrays it
    was given). Maps compare by identity (compare ``labels`` with
    ``numpy.array_equal`` for content).
    """

    labels: NDArray[np.int8]
    sharpness: NDArray[np.float64]
    margin: NDArray[np.float64]
    measure: str
    grid: tuple[int, int]

    def __post_init__(self) -> None:
        # copies, so that freezing them leaves the caller's arrays writeable
        for name, dtype in (("labels", np.int8), ("sharpness", np.float64), ("margin", np.float64)):
            try:
                a = np.array(getattr(self, name), dtype=dtype)
            except (TypeError, ValueError):
                raise InputError(
                    f"DepthMap {name}: expected an array of numbers, got {getattr(self, name)!r}"
                ) from None
            a.flags.writeable = False
            object.__setattr__(self, name, a)

    @classmethod
    def _trusted(
        cls,
        labels: NDArray[np.int8],
        sharpness: NDArray[np.float64],
        margin: NDArray[np.float64],
        measure: str,
        grid: tuple[int, int],
    ) -> DepthMap:
        """Construct from the C kernel's already read-only arrays (skips ``__init__``)."""
        obj = object.__new__(cls)
        obj.__dict__.update(
            labels=labels, sharpness=sharpness, margin=margin, measure=measure, grid=grid
        )
        return obj

    @property
    def n_images(self) -> int:
        """Number of images (focus settings) the map was computed from."""
        return int(self.sharpness.shape[0])

    def symbols(self) -> dict[int, str]:
        """Character used by :meth:`__str__` for each label value."""
        n = self.n_images
        names = {2: "NF", 3: "CMF"}.get(n)
        out = {UNKNOWN: "?", INVALID: "X"}
        for label in range(n):
            if names is not None:
                out[label] = names[n - 1 - label]
            else:
                out[label] = np.base_repr(label, 36) if label < 36 else "+"
        return out

    def __str__(self) -> str:
        sym = self.symbols()
        return "\n".join(" ".join(sym[int(v)] for v in row) for row in self.labels)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict: ``labels``, ``margin``, ``sharpness`` (``null`` where not finite),
        ``measure``, ``grid``, ``n_images``."""
        return {
            "labels": self.labels.tolist(),
            "margin": _jsonable(self.margin),
            "sharpness": _jsonable(self.sharpness),
            "measure": self.measure,
            "grid": list(self.grid),
            "n_images": self.n_images,
        }


def _jsonable(a: NDArray[np.float64]) -> Any:
    obj = a.astype(object)
    obj[~np.isfinite(a)] = None
    return obj.tolist()


# ------------------------------------------------------------------------ validation
def _check_options(options: dict[str, Any]) -> dict[str, Any]:
    opts: dict[str, Any] = dict(_DEFAULTS)
    for key, value in options.items():
        if key not in _DEFAULTS:
            raise ConfigError(
                f"depth_map: unknown option {key!r}{did_you_mean(key, _DEFAULTS)}; "
                f"known options: {', '.join(_DEFAULTS)}"
            )
        if value is None and key in ("saturation_level", "dark_level"):
            continue
        # a number: not a bool, nor text that float() would read
        if not is_real(value):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(f"{key}: expected a finite number, got {value!r}")
        opts[key] = v
    if opts["noise_sigma"] is not None and opts["noise_sigma"] < 0:
        raise ConfigError(f"noise_sigma: expected >= 0 DN, got {opts['noise_sigma']!r}")
    if opts["min_margin"] is not None and opts["min_margin"] < 1:
        raise ConfigError(f"min_margin: expected >= 1 (a ratio), got {opts['min_margin']!r}")
    frac = opts["max_clipped_fraction"]
    if frac is not None and not 0 <= frac <= 1:
        raise ConfigError(f"max_clipped_fraction: expected a fraction in [0, 1], got {frac!r}")
    sat, dark = opts["saturation_level"], opts["dark_level"]
    if sat is not None and sat <= 0:
        raise ConfigError(f"saturation_level: expected > 0 DN, got {sat!r}")
    if dark is not None and dark < 0:
        raise ConfigError(f"dark_level: expected >= 0 DN, got {dark!r}")
    return opts


def _check_grid(grid: Any) -> tuple[int, int]:
    try:
        rows, cols = grid
    except (TypeError, ValueError):
        raise ConfigError(f"grid: expected (rows, cols), got {grid!r}") from None
    for v in (rows, cols):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
            raise ConfigError(f"grid: expected (rows, cols) of positive integers, got {grid!r}")
    return int(rows), int(cols)


def _check_measure(measure: Any) -> str:
    if not isinstance(measure, str) or measure not in MEASURES:
        hint = did_you_mean(measure, MEASURES) if isinstance(measure, str) else ""
        raise ConfigError(
            f"measure: unknown focus measure {measure!r}{hint}; expected one of "
            f"{', '.join(MEASURES)}"
        )
    return measure


def _check_dtype(name: str, dtype: np.dtype[Any]) -> None:
    if dtype not in _DTYPES:
        if dtype.newbyteorder("=") in _DTYPES:
            raise InputError(
                f"{name}: {dtype.name} in non-native byte order (dtype {dtype.str!r}); "
                f"convert it first, e.g. images.astype({dtype.newbyteorder('=').str!r})"
            )
        raise InputError(
            f"{name}: unsupported dtype {dtype.name}; expected uint8, uint16, float32 or float64"
        )


def _is_normalisation(obj: Any) -> bool:
    from focusnav.perception._normalise import GainNormalisation  # it imports this module

    return isinstance(obj, GainNormalisation)


def _is_colour(shape: tuple[int, ...]) -> bool:
    return len(shape) == 3 and shape[-1] in (3, 4)


def _too_many(shape: tuple[int, ...]) -> InputError:
    hint = ""
    if _is_colour(shape):
        hint = f"; an array of shape {shape} looks like one colour frame (H, W, channels): "
        hint += split_rgb_hint(shape)
    return InputError(f"images: at most 127 images fit an int8 label, got {shape[0]}{hint}")


def _check_stack_array_kind(shape: tuple[int, ...]) -> None:
    """Refuse an array that is one colour frame given as a stack."""
    if looks_like_colour_frame(shape):
        raise InputError(
            f"images: an array of shape {shape} is one colour frame (H, W, channels), not a "
            f"stack of {shape[0]} images {shape[2]} px wide: {split_rgb_hint(shape)}"
        )


def _check_stack_array(images: NDArray[Any]) -> None:
    """The checks of :func:`check_images` for an (n, H, W) array, without making views."""
    _check_dtype("images", images.dtype)
    n = images.shape[0]
    _check_stack_array_kind(images.shape)
    if n < 2:
        raise InputError(f"images: expected at least 2 images (nearest focus first), got {n}")
    if n > 127:
        raise _too_many(images.shape)
    if images.shape[1] == 0 or images.shape[2] == 0:
        raise InputError(f"images[0]: empty image of shape {images.shape[1:]}")


def check_images(images: Any) -> list[NDArray[Any]]:
    """Validate a focal stack and return it as a list of 2-D arrays (views, never copies).

    Raises
    ------
    InputError
        Naming the argument (``images`` or ``images[i]``), what was expected and what came.
    """
    if isinstance(images, np.ndarray):
        if images.ndim != 3:
            raise InputError(
                f"images: expected a sequence of 2-D images or an (n, H, W) array, got an "
                f"array of shape {images.shape}"
            )
        _check_stack_array_kind(images.shape)
        _check_dtype("images", images.dtype)
        stack: list[NDArray[Any]] = list(images)
    elif isinstance(images, str | bytes) or not isinstance(images, Sequence):
        raise InputError(
            f"images: expected a sequence of 2-D images or an (n, H, W) array, got "
            f"{type(images).__name__}"
        )
    else:
        stack = []
        for i, im in enumerate(images):
            try:
                a = im if isinstance(im, np.ndarray) else np.asarray(im)
            except ValueError:  # ragged nested lists
                raise InputError(
                    f"images[{i}]: expected a 2-D image (rows of equal length), got a ragged "
                    f"{type(im).__name__}"
                ) from None
            if a.ndim != 2:
                hint = f" (an (H, W, channels) colour frame: {split_rgb_hint(a.shape)})"
                raise InputError(
                    f"images[{i}]: expected a 2-D image, got shape {a.shape}"
                    + (hint if _is_colour(a.shape) else "")
                )
            _check_dtype(f"images[{i}]", a.dtype)
            stack.append(a)
    if len(stack) < 2:
        raise InputError(
            f"images: expected at least 2 images (nearest focus first), got {len(stack)}"
        )
    if len(stack) > 127:
        shape = images.shape if isinstance(images, np.ndarray) else (len(stack),)
        raise _too_many(shape)
    first = stack[0]
    if first.size == 0:
        raise InputError(f"images[0]: empty image of shape {first.shape}")
    for i, a in enumerate(stack[1:], start=1):
        if a.shape != first.shape:
            raise InputError(
                f"images[{i}]: expected shape {first.shape} like images[0], got {a.shape}"
            )
        if a.dtype != first.dtype:
            raise InputError(
                f"images[{i}]: expected dtype {first.dtype.name} like images[0], got {a.dtype.name}"
            )
    return stack


def full_scale(dtype: np.dtype[Any]) -> float:
    """Full-scale value in DN: 65535 for uint16, else 255 (floats are taken as 8-bit DN)."""
    return 65535.0 if dtype == np.uint16 else 255.0


# ------------------------------------------------------------------------- the map
def depth_map(
    images: Sequence[NDArray[Any]] | NDArray[Any],
    *,
    grid: tuple[int, int] = (5, 8),
    measure: str = "sad",
    normalisation: GainNormalisation | None = None,
    **options: Any,
) -> DepthMap:
    """Label each grid region with the image (focus setting) in which it is sharpest.

    Parameters
    ----------
    images : sequence of n >= 2 (H, W) ndarrays, or (n, H, W) ndarray
        The focal stack, **nearest focus first**. uint8, uint16, float32 or float64, all of
        the same shape and dtype; floats are taken as-is in DN (e.g. 0-255: scale images
        in 0..1 by 255, or every cell reads as dark and INVALID). Any memory layout
        (non-contiguous, read-only, memmap); never modified.
    grid : (rows, cols), default (5, 8)
        Region grid (the paper's 8 columns x 5 rows). Region edges fall at ``r*H//rows`` and
        ``c*W//cols``; every region must be at least 3 x 3 pixels.
    measure : str, default "sad"
        Focus measure, one of :data:`MEASURES` (see :mod:`focusnav.perception._measures`
        for the exact terms of each and which pixel pairs belong to a region).
    normalisation : GainNormalisation, optional
        Per-camera correction ``gain[k] * I + offset[k]``; the result is that of measuring
        the corrected images. It is applied exactly to the region statistics (the
        difference measures scale by ``gain`` or, for ``tenengrad``, ``gain**2``, the
        offset cancelling; ``glvn`` uses the corrected region mean and variance), so the
        pixels are never converted. Saturation, darkness and non-finite values are judged
        on the raw pixels.
    **options
        noise_sigma : float, DN, default 1.0
            Sensor noise; a cell is UNKNOWN when every image's sharpness is below the
            expected sharpness of pure Gaussian noise of this sigma (scaled by the
            normalisation gain of each camera).
        min_margin : float, default 1.03
            A cell is UNKNOWN when winner / runner-up < this ratio.
        saturation_level : float, DN, default full scale (255; 65535 for uint16)
            A pixel at or above it counts as clipped.
        dark_level : float, DN, default 2/255 of full scale (2; 514 for uint16)
            A pixel at or below it counts as clipped.
        max_clipped_fraction : float, default 0.5
            A cell is INVALID when more than this fraction of its pixels is clipped in any
            image. Any non-finite pixel makes its cell INVALID.

    Returns
    -------
    DepthMap

    Raises
    ------
    InputError
        Bad images (naming ``images`` or ``images[i]``).
    ConfigError
        Bad grid, measure or option.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> sharp = rng.integers(0, 256, (30, 40)).astype(np.float64)
    >>> soft = (sharp + np.roll(sharp, 1, 0) + np.roll(sharp, 1, 1)) / 3
    >>> print(depth_map([sharp, soft], grid=(1, 2)))
    N N
    """
    opts = _check_options(options) if options else _DEFAULTS
    rows, cols = _check_grid(grid)
    measure = _check_measure(measure)
    stack: NDArray[Any] | list[NDArray[Any]]
    if isinstance(images, np.ndarray) and images.ndim == 3:
        _check_stack_array(images)  # no per-image views: this is the hot path
        stack = images
    else:
        stack = check_images(images)
    n = len(stack)
    h, w = stack[0].shape
    re, ce, area = _geometry(h, w, rows, cols)
    dtype = stack[0].dtype
    fs = full_scale(dtype)
    sat = fs if opts["saturation_level"] is None else opts["saturation_level"]
    dark = 2.0 * fs / 255.0 if opts["dark_level"] is None else opts["dark_level"]
    if dark >= sat:
        raise ConfigError(
            f"dark_level: expected below saturation_level ({sat:g} DN for {dtype.name}), "
            f"got {dark:g} DN{' (the default)' if opts['dark_level'] is None else ''}"
        )

    if normalisation is not None and not _is_normalisation(normalisation):
        raise ConfigError(
            f"normalisation: expected a GainNormalisation (from a file: "
            f"GainNormalisation.load(path)), got {type(normalisation).__name__} "
            f"{normalisation!r}"
        )
    if normalisation is not None and normalisation.n_cameras != n:
        raise InputError(
            f"images: this normalisation is for {normalisation.n_cameras} cameras, got {n} images"
        )

    bad: NDArray[np.bool_]
    if dtype.kind == "u":
        # One pass of the C kernel over each image gives the sad region sums and the
        # clipped-pixel counts; for the other measures only the counts are used (they cost
        # about as much as reading the pixels once).
        imgs: Any = stack
        if isinstance(stack, np.ndarray):
            if stack.strides[2] != stack.itemsize:
                imgs = np.ascontiguousarray(stack)
        else:
            imgs = [a if a.strides[1] == a.itemsize else np.ascontiguousarray(a) for a in stack]
        # v <= dark <=> v <= floor(dark) and v >= sat <=> v >= ceil(sat) for integers.
        dark_i = max(math.floor(dark), -1)
        sat_i = min(math.ceil(sat), int(fs) + 1)
        kernel = _c_kernel()
        sharp_c, _clipped, bad = kernel.region_sad(
            imgs, re, ce, _C_MEASURES.get(measure, 1), dark_i, sat_i, opts["max_clipped_fraction"]
        )
        if measure in _C_MEASURES:
            floor = _unit_floor(h, w, rows, cols, measure)
            if normalisation is None:
                labels, margin = kernel.classify(
                    sharp_c, floor, bad, opts["min_margin"], opts["noise_sigma"]
                )
                return DepthMap._trusted(labels, sharp_c, margin, measure, (rows, cols))
            # Normalised: sad of g * I + o is g * sad(I) (the offset cancels in
            # differences), so the correction is applied to the region sums and the pixels
            # stay uint8/uint16.
            g = normalisation.gain[:, None, None]
            return _classify(
                sharp_c * g,
                floor * (opts["noise_sigma"] * g),
                bad,
                opts["min_margin"],
                measure,
                (rows, cols),
            )
    else:
        # Floats: clipped and non-finite pixels counted here.
        max_clipped = opts["max_clipped_fraction"] * area
        bad = np.zeros((rows, cols), dtype=bool)
        for k in range(n):
            raw = stack[k]
            with np.errstate(invalid="ignore"):
                usable = raw > dark
                usable &= raw < sat  # False for nan and +-inf too
            if usable.all():  # the usual case: one test for both kinds
                continue
            with np.errstate(invalid="ignore"):
                clipped_k = (raw >= sat) | (raw <= dark)
            if clipped_k.any():
                bad |= _measures.region_counts(clipped_k, re, ce) > max_clipped
            nonfinite = ~np.isfinite(raw)
            if nonfinite.any():
                bad |= _measures.region_counts(nonfinite, re, ce) > 0

    # NumPy/OpenCV measures, on the raw pixels (clipping and non-finite values are judged
    # on them); a normalisation is applied to the region statistics afterwards.
    sharp = np.empty((n, rows, cols), dtype=np.float64)
    means = np.empty((n, rows, cols), dtype=np.float64) if measure == "glvn" else None
    for k in range(n):
        if means is None:
            sharp[k] = _measures.region_sharpness(stack[k], measure, re, ce)
        else:  # glvn: variance (DN**2) for now, the ratio below
            means[k], sharp[k] = _measures.region_moments(stack[k], re, ce)
    sigma = np.full(n, opts["noise_sigma"], dtype=np.float64)
    if normalisation is not None:
        # Exact for an affine correction g * I + o: region sums of differences scale by
        # g ** GAIN_POWER; the mean becomes g * mean + o and the variance g**2 * var.
        g = normalisation.gain[:, None, None]
        sigma = sigma * normalisation.gain
        with np.errstate(invalid="ignore", over="ignore"):
            if means is None:
                sharp *= g ** _measures.GAIN_POWER[measure]
            else:
                means = means * g + normalisation.offset[:, None, None]
                sharp *= g * g
    if means is not None:
        with np.errstate(invalid="ignore", divide="ignore"):
            sharp = _measures.glvn_of_moments(means, sharp)
        floor = _measures.noise_floor(measure, sigma, re, ce, means)
    else:
        floor = _measures.noise_floor(measure, sigma, re, ce)
    return _classify(sharp, floor, bad, opts["min_margin"], measure, (rows, cols))


# Measures the C kernel computes, with their vertical row lag.
_C_MEASURES = {"sad": 1, "sad_interlaced": 2}


_KERNEL: Any = None


def _c_kernel() -> Any:
    global _KERNEL
    if _KERNEL is not None:
        return _KERNEL
    try:
        kernel = importlib.import_module("focusnav.perception._sadkernel")
    except ImportError as exc:  # a source checkout without ``build_ext``
        raise FocusnavError(
            "the C kernel focusnav.perception._sadkernel is not built; install with "
            "'pip install .' (needs a C compiler) or run 'python setup.py build_ext --inplace'"
        ) from exc
    _KERNEL = kernel
    return _KERNEL


@lru_cache(maxsize=32)
def _unit_floor(h: int, w: int, rows: int, cols: int, measure: str) -> NDArray[np.float64]:
    """Noise floor (rows, cols) at sigma = 1 DN for measures proportional to sigma."""
    re, ce, _ = _geometry(h, w, rows, cols)
    f = _measures.noise_floor(measure, np.ones(1), re, ce)[0]
    f.flags.writeable = False
    return f


@lru_cache(maxsize=32)
def _geometry(
    h: int, w: int, rows: int, cols: int
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Region edges and areas for an image size and grid (cached, read-only)."""
    if h < _MIN_REGION * rows or w < _MIN_REGION * cols:
        raise InputError(
            f"images: shape {(h, w)} is too small for grid {(rows, cols)}: each region needs "
            f"at least {_MIN_REGION} x {_MIN_REGION} pixels"
        )
    re = _measures.region_edges(h, rows)
    ce = _measures.region_edges(w, cols)
    area = (np.diff(re)[:, None] * np.diff(ce)[None, :]).astype(np.float64)
    for a in (re, ce, area):
        a.flags.writeable = False
    return re, ce, area


def _classify(
    sharp: NDArray[np.float64],
    floor: NDArray[np.float64],
    bad: NDArray[np.bool_],
    min_margin: float,
    measure: str,
    grid: tuple[int, int],
) -> DepthMap:
    """Turn region sharpness into labels and margins.

    Per cell: INVALID if ``bad`` or any image's sharpness is not finite; otherwise the
    winner is the first (nearest-focus) maximum, ``margin = best / runner-up`` (``inf``
    if the runner-up is 0, ``nan`` if both are), and the cell is UNKNOWN if every image is
    below its noise floor or ``not margin >= min_margin``. Implemented once, in C, for
    every measure.
    """
    labels, margin = _c_kernel().classify(
        np.ascontiguousarray(sharp, dtype=np.float64),
        np.ascontiguousarray(floor, dtype=np.float64),
        np.ascontiguousarray(bad, dtype=np.bool_),
        float(min_margin),
    )
    sharp = np.asarray(sharp, dtype=np.float64)
    for a in (labels, sharp, margin):  # arrays of this call alone: frozen, not copied
        a.flags.writeable = False
    return DepthMap._trusted(labels, sharp, margin, measure, grid)
