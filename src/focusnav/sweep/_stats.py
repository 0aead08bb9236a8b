"""Confidence intervals for the reproduction report: rates and counts per hour."""

from __future__ import annotations

import math

from scipy import stats

from focusnav._util import ConfigError

__all__ = ["clopper_pearson", "poisson_rate_interval", "wilson"]


def _check(k: int, n: int, confidence: float) -> None:
    if isinstance(k, bool) or isinstance(n, bool) or int(k) != k or int(n) != n:
        raise ConfigError(f"interval: expected integer counts, got k={k!r}, n={n!r}")
    if n < 0 or k < 0 or k > n:
        raise ConfigError(f"interval: expected 0 <= k <= n, got k={k!r}, n={n!r}")
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"interval: confidence must be in (0, 1), got {confidence!r}")


def wilson(k: int, n: int, *, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a proportion ``k / n``.

    Returns ``(nan, nan)`` for ``n = 0`` (no trials: nothing is known).

    Examples
    --------
    >>> lo, hi = wilson(10, 10)
    >>> round(lo, 3), hi
    (0.722, 1.0)
    """
    _check(k, n, confidence)
    if n == 0:
        return (math.nan, math.nan)
    z = float(stats.norm.ppf(0.5 + confidence / 2.0))
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def clopper_pearson(k: int, n: int, *, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval for a proportion ``k / n``; conservative, and the
    right one near 0 % and 100 % (e.g. "every dropoff detected").

    Returns ``(nan, nan)`` for ``n = 0``.

    Examples
    --------
    >>> lo, hi = clopper_pearson(25, 25)
    >>> round(lo, 3), hi
    (0.863, 1.0)
    """
    _check(k, n, confidence)
    if n == 0:
        return (math.nan, math.nan)
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return (lo, hi)


def poisson_rate_interval(
    count: int, exposure_h: float, *, confidence: float = 0.95
) -> tuple[float, float]:
    """Exact (Garwood) interval for a Poisson rate: ``count`` events in ``exposure_h`` hours.

    Returns
    -------
    (lo, hi) : tuple of float, events per hour; ``(nan, nan)`` without exposure.

    Examples
    --------
    >>> lo, hi = poisson_rate_interval(1, 2.0)   # the paper: one contact in two hours
    >>> round(lo, 4), round(hi, 3)
    (0.0127, 2.786)
    """
    _check(count, count, confidence)
    if not (math.isfinite(exposure_h) and exposure_h >= 0):
        raise ConfigError(f"poisson_rate_interval: exposure_h must be >= 0, got {exposure_h!r}")
    if exposure_h == 0:
        return (math.nan, math.nan)
    a = 1.0 - confidence
    lo = 0.0 if count == 0 else float(stats.chi2.ppf(a / 2, 2 * count)) / 2.0
    hi = float(stats.chi2.ppf(1 - a / 2, 2 * count + 2)) / 2.0
    return (lo / exposure_h, hi / exposure_h)
