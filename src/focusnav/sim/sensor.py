"""The camera sensor: radiance on the sensor to 8-bit pixel values (DESIGN §5).

In order: vignetting -> per-camera gain -> shot noise -> read noise -> offset -> 8-bit
quantisation and clipping. ``exposure_dn`` converts scene radiance to digital numbers, so
an outdoor scene in sun behind an ND filter is just a smaller exposure. Interlace and
motion blur are options the renderer honours (they need the robot's velocity).

Noise is drawn from the ``rng`` given to each call: the same seed gives the same frames;
a static scene still gives frames that differ (a frozen-frame detector relies on it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, did_you_mean, is_real

__all__ = ["SensorModel"]


def _check(name: str, value: Any, *, lo: float, lo_inclusive: bool = True) -> float:
    if not is_real(value):
        raise ConfigError(f"SensorModel.{name}: expected a number, got {value!r}")
    v = float(value)
    ok = math.isfinite(v) and (v >= lo if lo_inclusive else v > lo)
    if not ok:
        rel = ">=" if lo_inclusive else ">"
        raise ConfigError(f"SensorModel.{name}: expected a finite number {rel} {lo}, got {value!r}")
    return v


@dataclass(frozen=True)
class SensorModel:
    """Sensor and exposure settings, shared by all cameras except where per camera.

    Parameters
    ----------
    exposure_dn : float, DN per unit radiance
        Digital numbers produced by radiance 1 at unit gain (so a 0.5-albedo floor in
        unit light gives ~100 DN at the default). Outdoors in sun (scene illuminance
        ~10-50), an ND filter is ``exposure_dn`` divided by its attenuation.
    gains : tuple of float, or float
        Per-camera gain multipliers (one per camera, or one for all). Mismatch between
        cameras is the largest threat to depth from focus: keep them equal unless
        studying it.
    vignetting : float
        Relative fall-off of the signal at the image corner: the gain is
        ``1 - vignetting * (r / r_corner)**2`` (a cos^4-like profile, >= 0).
    electrons_per_dn : float
        Conversion gain: shot noise in DN has variance ``signal_dn / electrons_per_dn``.
    read_noise_dn : float, DN
        Standard deviation of the signal-independent read noise.
    offset_dn : float, DN
        Black level added before quantisation.
    interlace : bool
        Compose each frame from two fields 1/60 s apart (even rows from the first, odd rows
        from the second); needs the robot's velocity, otherwise both fields are the same.
    exposure_s : float, s
        Exposure time for motion blur (0 disables it); the renderer averages
        ``motion_samples`` poses over it.
    motion_samples : int
        Poses averaged per field when ``exposure_s > 0``.
    field_interval_s : float, s
        Time between the two fields of an interlaced frame.
    """

    exposure_dn: float = 200.0
    gains: tuple[float, ...] | float = 1.0
    vignetting: float = 0.15
    electrons_per_dn: float = 100.0
    read_noise_dn: float = 0.8
    offset_dn: float = 2.0
    interlace: bool = False
    exposure_s: float = 0.0
    motion_samples: int = 3
    field_interval_s: float = 1.0 / 60.0
    _vig_cache: dict[tuple[int, int], NDArray[np.float32]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        _check("exposure_dn", self.exposure_dn, lo=0.0, lo_inclusive=False)
        _check("electrons_per_dn", self.electrons_per_dn, lo=0.0, lo_inclusive=False)
        _check("read_noise_dn", self.read_noise_dn, lo=0.0)
        _check("offset_dn", self.offset_dn, lo=0.0)
        _check("exposure_s", self.exposure_s, lo=0.0)
        _check("field_interval_s", self.field_interval_s, lo=0.0, lo_inclusive=False)
        v = _check("vignetting", self.vignetting, lo=0.0)
        if v >= 1.0:
            raise ConfigError(f"SensorModel.vignetting: expected a number in [0, 1), got {v!r}")
        if not isinstance(self.interlace, bool | np.bool_):
            raise ConfigError(
                f"SensorModel.interlace: expected true or false, got {self.interlace!r}"
            )
        if (
            isinstance(self.motion_samples, bool)
            or not isinstance(self.motion_samples, int)
            or self.motion_samples < 1
        ):
            raise ConfigError(
                f"SensorModel.motion_samples: expected an integer >= 1, got {self.motion_samples!r}"
            )
        g = self.gains
        if isinstance(g, str) or not isinstance(g, int | float | Sequence | np.ndarray):
            raise ConfigError(
                f"SensorModel.gains: expected a number or one number per camera, got {g!r}"
            )
        gs = (g,) if isinstance(g, int | float) else tuple(g)
        for x in gs:
            _check("gains", x, lo=0.0, lo_inclusive=False)
        object.__setattr__(
            self,
            "gains",
            float(gs[0]) if isinstance(g, int | float) else tuple(float(x) for x in gs),
        )

    def with_updates(self, **changes: Any) -> SensorModel:
        """A copy with fields changed; unknown names raise with a did-you-mean."""
        known = {f.name for f in fields(self) if not f.name.startswith("_")}
        for k in changes:
            if k not in known:
                raise ConfigError(f"SensorModel has no parameter {k!r}{did_you_mean(k, known)}")
        return replace(self, **changes)

    def camera_gains(self, n: int, override: Sequence[float] | None = None) -> NDArray[np.float64]:
        """Per-camera gains for ``n`` cameras (``override`` replaces the configured ones)."""
        g: Any = self.gains if override is None else override
        name = "SensorModel.gains" if override is None else "gains"
        if isinstance(g, int | float):
            out = np.full(n, float(g))
        else:
            out = np.asarray([float(x) for x in g], dtype=np.float64)
            if out.shape != (n,):
                raise ConfigError(f"{name}: expected one gain per camera ({n}), got {len(out)}")
        if not np.all(np.isfinite(out) & (out > 0)):
            raise ConfigError(f"{name}: expected positive finite gains, got {out.tolist()}")
        return out

    def vignette(self, height: int, width: int) -> NDArray[np.float32]:
        """Relative illumination ``(H, W)`` (1 at the centre)."""
        key = (height, width)
        if key not in self._vig_cache:
            r = np.hypot(
                (np.arange(height) - (height - 1) / 2)[:, None],
                (np.arange(width) - (width - 1) / 2)[None, :],
            )
            rc = math.hypot((height - 1) / 2, (width - 1) / 2)
            self._vig_cache[key] = (1.0 - self.vignetting * (r / rc) ** 2).astype(np.float32)
        return self._vig_cache[key]

    def expose(
        self,
        radiance: NDArray[np.floating],
        *,
        rng: np.random.Generator,
        gains: Sequence[float] | None = None,
    ) -> NDArray[np.uint8]:
        """Radiance at the sensor to 8-bit images.

        Parameters
        ----------
        radiance : (n, H, W) ndarray of float
            Defocused scene radiance per camera.
        rng : numpy.random.Generator
            Source of the shot and read noise.
        gains : sequence of float, optional
            Per-camera gains replacing :attr:`gains` for this call (fault injection).

        Returns
        -------
        images : (n, H, W) ndarray of uint8
        """
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
        rad = np.asarray(radiance, dtype=np.float32)
        if rad.ndim != 3:
            raise ConfigError(f"radiance: expected shape (n, H, W), got {rad.shape}")
        n, h, w = rad.shape
        g = self.camera_gains(n, gains)
        out = np.empty((n, h, w), dtype=np.uint8)
        for i in range(n):
            out[i] = self.expose_camera(rad[i], float(g[i]), self.noise(rng, h, w))
        return out

    def noise(self, rng: np.random.Generator, height: int, width: int) -> NDArray[np.float32]:
        """One camera's standard normal noise field, as :meth:`expose` draws it."""
        return rng.standard_normal((height, width), dtype=np.float32)

    def expose_camera(
        self, radiance: NDArray[np.float32], gain: float, noise: NDArray[np.float32]
    ) -> NDArray[np.uint8]:
        """One camera's image from its radiance ``(H, W)``, gain and :meth:`noise` field.

        :meth:`expose` is this for each camera in turn, with the noise drawn in camera order
        from its generator; a caller that draws the fields the same way (say, before
        exposing the cameras on threads) gets the same images.
        """
        h, w = radiance.shape
        sig = radiance * np.float32(self.exposure_dn * gain) * self.vignette(h, w)
        np.maximum(sig, 0.0, out=sig)
        # shot (Poisson, Gaussian approximation) and read noise in one normal draw
        sd = np.sqrt(
            sig * np.float32(1.0 / self.electrons_per_dn) + np.float32(self.read_noise_dn**2)
        )
        dn = sig + sd * noise + np.float32(self.offset_dn)
        np.rint(dn, out=dn)
        np.clip(dn, 0, 255, out=dn)
        return dn.astype(np.uint8)
