"""Per-camera gain/offset normalisation learned from a calibration clip.

Inter-camera gain mismatch is the largest threat to a sharpness comparison: every measure
scales with the gain (``sad`` linearly), so a camera 10 % hotter than its neighbours wins
cells it should lose. Defocus does not change the local mean brightness of a scene, so
the block means of the cameras' images of the same scene must agree; a least-squares fit
of each camera's block means against a reference camera's gives the affine correction
``I' = gain * I + offset`` that makes them agree.

Fitting against one camera (not the cameras' average) makes the fit equivariant: if
every camera's response is changed by its own ``a_k * I + b_k`` (``a_k > 0``), the
corrected images change only by the reference camera's common ``a * I + b``, which no
sharpness comparison can see.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, InputError
from focusnav.perception._depth import check_images, full_scale

__all__ = ["GainNormalisation"]

_FORMAT = "focusnav.gain_normalisation"


@dataclass(frozen=True)
class GainNormalisation:
    """Affine per-camera correction ``I'_k = gain[k] * I_k + offset[k]``.

    Parameters
    ----------
    gain : (n,) array_like
        Positive multiplicative corrections, one per camera (nearest focus first).
    offset : (n,) array_like, DN
        Additive corrections.

    Examples
    --------
    >>> g = GainNormalisation(gain=[1.0, 0.5], offset=[0.0, 10.0])
    >>> g.apply([np.full((2, 2), 100, np.uint8), np.full((2, 2), 100, np.uint8)])[:, 0, 0]
    array([100.,  60.])
    """

    gain: NDArray[np.float64]
    offset: NDArray[np.float64]

    def __post_init__(self) -> None:
        arrays = []
        for name in ("gain", "offset"):
            raw = getattr(self, name)
            try:
                a = np.array(raw, dtype=np.float64)
            except (TypeError, ValueError):
                a = None
            bad_kind = np.asarray(raw).dtype.kind not in "iuf" if a is not None else True
            if a is None or bad_kind or a.ndim != 1:
                raise ConfigError(
                    f"GainNormalisation.{name}: expected one number per camera, got {raw!r}"
                )
            arrays.append(a)
        gain, offset = arrays
        if gain.size < 2 or gain.shape != offset.shape:
            raise ConfigError(
                f"GainNormalisation: expected gain and offset of equal length >= 2, got "
                f"{gain.size} and {offset.size}"
            )
        if not (np.isfinite(gain).all() and (gain > 0).all()):
            raise ConfigError(
                f"GainNormalisation.gain: expected positive finite values, got {gain}"
            )
        if not np.isfinite(offset).all():
            raise ConfigError(f"GainNormalisation.offset: expected finite values, got {offset}")
        gain.flags.writeable = False
        offset.flags.writeable = False
        object.__setattr__(self, "gain", gain)
        object.__setattr__(self, "offset", offset)

    @property
    def n_cameras(self) -> int:
        """Number of cameras the normalisation was made for."""
        return int(self.gain.size)

    @classmethod
    def identity(cls, n: int) -> GainNormalisation:
        """No correction for ``n`` cameras."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
            raise ConfigError(f"GainNormalisation.identity: expected n >= 2 cameras, got {n!r}")
        return cls(gain=np.ones(int(n)), offset=np.zeros(int(n)))

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(
        cls,
        frames: Sequence[Sequence[NDArray[Any]] | NDArray[Any]],
        *,
        block: int = 32,
        reference: int = 0,
        max_clipped_fraction: float = 0.01,
        min_correlation: float = 0.99,
    ) -> GainNormalisation:
        """Learn the correction from a calibration clip.

        Parameters
        ----------
        frames : sequence of (n, H, W) stacks
            Synchronised stacks (nearest focus first) of scenes with varied brightness;
            any content (defocus does not change block means), best with broad areas of
            different brightness rather than fine detail only.
        block : int, px, default 32
            Side of the square blocks whose means are compared (larger tolerates more
            image shift between the cameras).
        reference : int, default 0
            Camera whose response the others are mapped onto (its gain is 1, offset 0).
        max_clipped_fraction : float, default 0.01
            Blocks with more clipped (0 or full-scale) pixels than this in any camera are
            ignored.
        min_correlation : float, default 0.99
            A camera whose block means correlate less than this with the reference's is
            refused: the least-squares slope shrinks by about the correlation when the blocks
            differ by texture (which the cameras' viewpoints and blurs change) rather than by
            brightness. A rendered bare floor gave correlations 0.95 and 0.85, and gains
            0.93 and 0.84 for identical cameras.

        Returns
        -------
        GainNormalisation
            Maps every camera onto the reference camera's response.

        Raises
        ------
        InputError
            Empty clip, inconsistent stacks, too little brightness variation to fit, or a
            camera that does not correlate with the reference (``min_correlation``).
        """
        if isinstance(block, bool) or not isinstance(block, int) or block < 2:
            raise ConfigError(f"block: expected an integer >= 2 pixels, got {block!r}")
        if not (isinstance(min_correlation, int | float) and -1 <= min_correlation <= 1):
            raise ConfigError(
                f"min_correlation: expected a correlation in [-1, 1], got {min_correlation!r}"
            )
        mcf = max_clipped_fraction
        if isinstance(mcf, bool) or not isinstance(mcf, int | float) or not 0 <= mcf <= 1:
            raise ConfigError(f"max_clipped_fraction: expected a fraction in [0, 1], got {mcf!r}")
        if isinstance(frames, np.ndarray) and frames.ndim == 3:
            frames = [frames]
        if isinstance(frames, str | bytes) or not isinstance(frames, Sequence | np.ndarray):
            raise InputError(
                f"frames: expected a sequence of (n, H, W) stacks, got {type(frames).__name__}"
                + (" (make a list of it first)" if isinstance(frames, Iterator) else "")
            )
        if len(frames) == 0:
            raise InputError("frames: expected at least one (n, H, W) stack, got none")
        means: list[NDArray[np.float64]] = []
        shape = None
        for t, stack_in in enumerate(frames):
            try:
                stack = check_images(stack_in)
            except InputError as exc:
                raise InputError(f"frames[{t}]: {exc}") from None
            if shape is None:
                shape = (len(stack), *stack[0].shape)
            elif (len(stack), *stack[0].shape) != shape:
                raise InputError(
                    f"frames[{t}]: expected {shape[0]} images of shape {shape[1:]} like "
                    f"frames[0], got {len(stack)} of shape {stack[0].shape}"
                )
            h, w = stack[0].shape
            if h < block or w < block:
                raise InputError(f"frames[{t}]: images {h}x{w} are smaller than block={block}")
            hb, wb = h // block, w // block
            fs = full_scale(stack[0].dtype)
            m = np.empty((len(stack), hb * wb))
            ok = np.ones(hb * wb, dtype=bool)
            for k, im in enumerate(stack):
                a = np.asarray(im[: hb * block, : wb * block], dtype=np.float64)
                a = a.reshape(hb, block, wb, block)
                m[k] = a.mean(axis=(1, 3)).reshape(-1)
                clipped = ((a <= 0) | (a >= fs) | ~np.isfinite(a)).mean(axis=(1, 3)).reshape(-1)
                ok &= clipped <= max_clipped_fraction
            means.append(m[:, ok])
        mm = np.concatenate(means, axis=1)
        n = mm.shape[0]
        if isinstance(reference, bool) or not isinstance(reference, int) or not 0 <= reference < n:
            raise ConfigError(
                f"reference: expected a camera index in 0..{n - 1}, got {reference!r}"
            )
        ref = mm[reference]
        if mm.shape[1] < 3 or np.ptp(ref) <= 1e-6 * max(1.0, float(np.abs(ref).max())):
            raise InputError(
                "frames: the calibration clip has too little brightness variation (or too "
                "few unclipped blocks) to fit a gain; show scenes with dark and bright areas"
            )
        gain = np.ones(n)
        offset = np.zeros(n)
        for k in range(n):
            if k == reference:
                continue
            gain[k], offset[k], r = _robust_line(mm[k], ref)
            if not r >= min_correlation:
                raise InputError(
                    f"camera {k}'s block brightness correlates only {r:.3f} with camera "
                    f"{reference}'s (need {min_correlation:g}), so the clip does not "
                    "determine the gains (a fit here would be off by about that factor): "
                    "what varies between blocks is texture, which defocus changes, not "
                    "brightness; show broad dark and bright areas (a large printed pattern, "
                    "a shadow edge)"
                )
        if not (np.isfinite(gain).all() and (gain > 0).all()):
            raise InputError(
                f"frames: fitted gains {gain} are not all positive; are the cameras "
                "looking at the same scene, in the right order?"
            )
        return cls(gain=gain, offset=offset)

    # ----------------------------------------------------------------- applying
    def apply(self, images: Sequence[NDArray[Any]] | NDArray[Any]) -> NDArray[np.float64]:
        """Corrected copy of a stack.

        Parameters
        ----------
        images : sequence of n (H, W) arrays or (n, H, W) array
            Nearest focus first, as for :func:`focusnav.depth_map`. Not modified.

        Returns
        -------
        (n, H, W) ndarray of float64, DN
        """
        stack = check_images(images)
        if len(stack) != self.n_cameras:
            raise InputError(
                f"images: this normalisation is for {self.n_cameras} cameras, got "
                f"{len(stack)} images"
            )
        out = np.empty((len(stack), *stack[0].shape), dtype=np.float64)
        for k, im in enumerate(stack):
            np.multiply(im, self.gain[k], out=out[k], casting="unsafe")
            out[k] += self.offset[k]
        return out

    # ---------------------------------------------------------------- files
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": _FORMAT,
            "version": 1,
            "gain": self.gain.tolist(),
            "offset": self.offset.tolist(),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the correction as JSON.

        Raises
        ------
        InputError
            A path that is not a file path, or a file that cannot be written (naming it).
        """
        if not isinstance(path, str | os.PathLike):
            raise InputError(f"path: expected a file path, got {path!r}")
        p = Path(path)
        try:
            p.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
        except OSError as exc:
            raise InputError(f"{p}: cannot write the gain normalisation: {exc}") from None

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GainNormalisation:
        """Read a correction written by :meth:`save`.

        Raises
        ------
        InputError
            Missing or unreadable file (naming it).
        ConfigError
            Not a focusnav gain normalisation, or bad values.
        """
        if not isinstance(path, str | os.PathLike):
            raise InputError(f"path: expected a file path, got {path!r}")
        p = Path(path)
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise InputError(f"{p}: no such file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"{p}: cannot read a gain normalisation: {exc}") from None
        if not isinstance(data, dict) or data.get("format") != _FORMAT:
            raise ConfigError(f"{p}: not a focusnav gain normalisation (format {_FORMAT!r})")
        missing = {"gain", "offset"} - set(data)
        if missing:
            raise ConfigError(f"{p}: missing key(s) {', '.join(sorted(missing))}")
        if data.get("version", 1) != 1:  # a hand-written file may leave it out
            raise ConfigError(
                f"{p}: version {data.get('version')!r} of the gain normalisation format; this "
                "focusnav reads version 1"
            )
        for key in ("gain", "offset"):
            vals = data[key]
            if not isinstance(vals, list) or not all(
                isinstance(x, int | float) and not isinstance(x, bool) for x in vals
            ):
                raise ConfigError(f"{p}: {key}: expected a list of numbers, got {vals!r}")
        try:
            return cls(gain=data["gain"], offset=data["offset"])
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{p}: {exc}") from None


def _robust_line(x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[float, float, float]:
    """Least-squares ``y = a x + b`` and the correlation of ``x`` and ``y``, refitted once
    without >3-sigma (MAD) outliers.

    Outliers are blocks where the cameras' slightly different viewpoints put an edge
    inside one camera's block but not another's.
    """
    keep = np.ones(x.size, dtype=bool)
    a, b, r = 1.0, 0.0, 0.0
    for _ in range(2):
        if keep.sum() < 3 or np.ptp(x[keep]) == 0 or np.ptp(y[keep]) == 0:
            break
        a, b = np.polyfit(x[keep], y[keep], 1)
        r = float(np.corrcoef(x[keep], y[keep])[0, 1])
        res = y - (a * x + b)
        mad = float(np.median(np.abs(res - np.median(res))))
        tol = max(3.0 * 1.4826 * mad, 1e-9 * max(1.0, float(np.abs(y).max())))
        keep = np.abs(res) <= tol
    return float(a), float(b), r
