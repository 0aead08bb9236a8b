"""Fault injection for simulated cameras.

A fault is written ``KIND[:key=value...]`` (``--fault black:camera=1:at=5`` on the command
line, or a ``[[faults]]`` table of a scenario) and parsed by :func:`parse_fault`. A
:class:`FaultInjector` applies a list of them to the simulated cameras in two places of the
loop: :meth:`FaultInjector.render_overrides` changes what the renderer does (``gain``,
``defocus``), :meth:`FaultInjector.apply` changes the delivered frames and stamps (all other
kinds). After each cycle the loop hands the pipeline's result to
:meth:`FaultInjector.observe`; :meth:`FaultInjector.report` then says, per fault, whether the
safety layer detected it and how long it took to stop.

Kinds (keys besides the common ``camera``, ``at`` (s, default 0) and ``for`` (s, default: to
the end of the run)):

========== ===================================================== =====================
kind       what happens from ``at`` on                            keys (default)
========== ===================================================== =====================
dead       the camera never delivers: no stack at all             —
stale      the camera re-sends its last frame with its old stamp  —
freeze     the camera repeats its frame bit for bit (new stamps)  —
black      the camera's frames are black                          —
saturate   the camera's frames are at full scale                  —
obstruct   a blurred dark blob covers most of the lens            ``fraction`` (0.8)
gain       the camera's gain is multiplied                        ``factor`` (0.5)
defocus    the camera's focus distance drifts                     ``focus_m`` (2.5 x nominal)
desync     the camera's stamp lags the others                     ``offset`` (0.1 s)
nan        NaN pixels (the stack becomes float32 for the run)     ``fraction`` (0.01)
drop       whole stacks are lost at random                        ``p`` (0.3)
delay      stacks arrive late (the frame and stamp of t - s)      ``s`` (0.5 s)
========== ===================================================== =====================
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from focusnav._util import ConfigError, did_you_mean

__all__ = ["DETECTORS", "KINDS", "FaultInjector", "FaultSpec", "parse_fault", "parse_faults"]

_COMMON = ("camera", "at", "for")

#: Each kind and its own keys with defaults (``None``: computed from the rig).
KINDS: dict[str, dict[str, float | None]] = {
    "dead": {},
    "stale": {},
    "freeze": {},
    "black": {},
    "saturate": {},
    "obstruct": {"fraction": 0.8},
    "gain": {"factor": 0.5},
    "defocus": {"focus_m": None},
    "desync": {"offset": 0.1},
    "nan": {"fraction": 0.01},
    "drop": {"p": 0.3},
    "delay": {"s": 0.5},
}

#: Which monitor fault kinds count as detecting each injected kind.
DETECTORS: dict[str, frozenset[str]] = {
    "dead": frozenset({"frame_timeout"}),
    "stale": frozenset({"stale", "frame_timeout", "desync", "latency"}),
    "freeze": frozenset({"frozen"}),
    "black": frozenset({"dark", "brightness_mismatch"}),
    "saturate": frozenset({"saturated", "brightness_mismatch"}),
    "obstruct": frozenset({"brightness_mismatch", "sharpness_collapse", "dark"}),
    "gain": frozenset(
        {
            "brightness_mismatch",
            "sharpness_collapse",
            "floor_anomaly",
            "floor_self_test",
            "saturated",
            "dark",
        }
    ),
    "defocus": frozenset({"floor_self_test", "floor_anomaly", "sharpness_collapse"}),
    "desync": frozenset({"desync"}),
    "nan": frozenset({"nonfinite"}),
    "drop": frozenset({"frame_timeout"}),
    "delay": frozenset({"latency", "stale", "frame_timeout"}),
}

#: Kinds that hit one camera (``camera`` defaults to 0); the others hit the whole stack.
_PER_CAMERA = frozenset(KINDS) - {"drop", "delay"}


@dataclass(frozen=True)
class FaultSpec:
    """One fault: ``kind`` on ``camera`` from ``at_s`` for ``duration_s`` (None: forever)."""

    kind: str
    camera: int | None = None
    at_s: float = 0.0
    duration_s: float | None = None
    params: Mapping[str, float] = field(default_factory=dict)

    def active(self, t: float) -> bool:
        if t < self.at_s:
            return False
        return self.duration_s is None or t < self.at_s + self.duration_s

    def __str__(self) -> str:
        parts = [self.kind]
        if self.camera is not None:
            parts.append(f"camera={self.camera}")
        parts.append(f"at={self.at_s:g}")
        if self.duration_s is not None:
            parts.append(f"for={self.duration_s:g}")
        parts += [f"{k}={v:g}" for k, v in self.params.items()]
        return ":".join(parts)


def _number(text: str, key: str, where: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(f"{where}: {key}={text!r} is not a number") from None
    if not math.isfinite(v):
        raise ConfigError(f"{where}: {key}={text!r} must be finite")
    return v


def make_fault(kind: str, *, where: str | None = None, **values: Any) -> FaultSpec:
    """Build a :class:`FaultSpec` from a kind and keyword values, validated."""
    where = where or f"fault {kind!r}"
    if kind not in KINDS:
        raise ConfigError(
            f"{where}: unknown fault kind {kind!r}{did_you_mean(kind, KINDS)}; "
            f"kinds: {', '.join(KINDS)}"
        )
    allowed = (*_COMMON, *KINDS[kind])
    params: dict[str, float] = {}
    camera: int | None = 0 if kind in _PER_CAMERA and kind != "dead" else None
    at, dur = 0.0, None
    for key, raw in values.items():
        if key not in allowed:
            raise ConfigError(
                f"{where}: {kind} has no key {key!r}{did_you_mean(key, allowed)}; keys: "
                f"{', '.join(allowed)}"
            )
        v = _number(str(raw), key, where) if not isinstance(raw, int | float) else float(raw)
        if isinstance(raw, bool) or not math.isfinite(v):
            raise ConfigError(f"{where}: {key}={raw} must be a finite number")
        if key == "camera":
            if kind not in _PER_CAMERA:
                raise ConfigError(f"{where}: {kind} hits the whole stack; it takes no camera")
            if v != int(v) or v < 0:
                raise ConfigError(f"{where}: camera={raw} must be a camera index >= 0")
            camera = int(v)
        elif key == "at":
            if v < 0:
                raise ConfigError(f"{where}: at={raw} must be >= 0 seconds")
            at = v
        elif key == "for":
            if v <= 0:
                raise ConfigError(f"{where}: for={raw} must be > 0 seconds")
            dur = v
        else:
            params[key] = v
    for key, default in KINDS[kind].items():
        if key not in params and default is not None:
            params[key] = default
    _check_params(kind, params, where)
    return FaultSpec(kind, camera, at, dur, params)


def _check_params(kind: str, p: Mapping[str, float], where: str) -> None:
    if kind in ("obstruct", "nan") and not 0 < p["fraction"] <= 1:
        raise ConfigError(f"{where}: fraction={p['fraction']:g} must be in (0, 1]")
    if kind == "drop" and not 0 < p["p"] <= 1:
        raise ConfigError(f"{where}: p={p['p']:g} must be a probability in (0, 1]")
    if kind == "gain" and p["factor"] <= 0:
        raise ConfigError(f"{where}: factor={p['factor']:g} must be > 0")
    if kind == "defocus" and "focus_m" in p and p["focus_m"] <= 0.02:
        raise ConfigError(f"{where}: focus_m={p['focus_m']:g} must be a distance > 0.02 m")
    if kind == "desync" and p["offset"] == 0:
        raise ConfigError(f"{where}: offset must not be 0")
    if kind == "delay" and p["s"] <= 0:
        raise ConfigError(f"{where}: s={p['s']:g} must be > 0 seconds")


def parse_fault(text: str) -> FaultSpec:
    """Parse ``KIND[:key=value...]``, e.g. ``"black:camera=1:at=5"``.

    Raises
    ------
    ConfigError
        Unknown kind or key (with a did-you-mean), malformed ``key=value``, bad value.

    Examples
    --------
    >>> parse_fault("black:camera=1:at=5")
    FaultSpec(kind='black', camera=1, at_s=5.0, duration_s=None, params={})
    >>> parse_fault("drop:p=0.5").params
    {'p': 0.5}
    """
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"--fault: expected KIND[:key=value...], got {text!r}")
    kind, *items = text.strip().split(":")
    where = f"--fault {text!r}"
    values: dict[str, str] = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key or not value:
            raise ConfigError(f"{where}: expected key=value, got {item!r}")
        if key in values:
            raise ConfigError(f"{where}: key {key!r} given twice")
        values[key] = value
    return make_fault(kind.strip(), where=where, **values)


def parse_faults(items: Iterable[str | Mapping[str, Any]]) -> list[FaultSpec]:
    """Parse strings (``--fault``) or tables (scenario ``[[faults]]`` with a ``kind`` key)."""
    out = []
    for i, item in enumerate(items):
        if isinstance(item, str):
            out.append(parse_fault(item))
        elif isinstance(item, Mapping):
            d = dict(item)
            kind = d.pop("kind", None)
            if not isinstance(kind, str):
                raise ConfigError(f"faults[{i}]: expected a 'kind' string, got {kind!r}")
            for key, value in d.items():  # a table's values are typed (text is for --fault)
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ConfigError(f"faults[{i}].{key}: expected a number, got {value!r}")
            out.append(make_fault(kind, where=f"faults[{i}]", **d))
        else:
            raise ConfigError(f"faults[{i}]: expected 'KIND:key=value' or a table, got {item!r}")
    return out


@dataclass
class _Track:
    spec: FaultSpec
    detected_t: float | None = None
    detector: str | None = None
    stop_t: float | None = None
    latched: bool = False


class FaultInjector:
    """Apply faults to simulated camera stacks and score the safety layer's response.

    Parameters
    ----------
    specs : sequence of FaultSpec or str
        The faults (strings are parsed with :func:`parse_fault`).
    n_cameras : int
    rng : numpy.random.Generator
        For ``drop`` and ``nan`` (the only randomness).
    focus_m : sequence of float, optional
        Nominal focus distance per camera (needed by ``defocus``).
    gains : sequence of float, optional
        Nominal per-camera gains of the sensor (``gain`` multiplies them; default 1).
    """

    def __init__(
        self,
        specs: Sequence[FaultSpec | str],
        *,
        n_cameras: int,
        rng: np.random.Generator,
        focus_m: Sequence[float] | None = None,
        gains: Sequence[float] | None = None,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
        if isinstance(n_cameras, bool) or not isinstance(n_cameras, int) or n_cameras < 1:
            raise ConfigError(f"n_cameras: expected an integer >= 1, got {n_cameras!r}")
        self.n_cameras = n_cameras
        self.rng = rng
        parsed = [parse_fault(s) if isinstance(s, str) else s for s in specs]
        for s in parsed:
            if not isinstance(s, FaultSpec):
                raise ConfigError(f"faults: expected FaultSpec or str, got {type(s).__name__}")
            if s.camera is not None and s.camera >= n_cameras:
                raise ConfigError(
                    f"fault {s}: camera {s.camera} does not exist (cameras 0..{n_cameras - 1})"
                )
        self.specs = parsed
        self.focus_m = None if focus_m is None else [float(f) for f in focus_m]
        self.gains = [1.0] * n_cameras if gains is None else [float(g) for g in gains]
        if len(self.gains) != n_cameras or (self.focus_m and len(self.focus_m) != n_cameras):
            raise ConfigError(f"focus_m/gains: expected one value per camera ({n_cameras})")
        if any(s.kind == "defocus" and "focus_m" not in s.params for s in parsed) and (
            self.focus_m is None
        ):
            raise ConfigError("fault defocus without focus_m= needs the nominal focus_m")
        self.float_stack = any(s.kind == "nan" for s in parsed)
        self._tracks = [_Track(s) for s in parsed]
        self._last: NDArray[Any] | None = None  # last delivered (post-fault) stack
        self._last_stamps: NDArray[np.float64] | None = None
        self._held: dict[int, tuple[NDArray[Any], float]] = {}  # stale/freeze per spec index
        self._max_delay = max((s.params["s"] for s in parsed if s.kind == "delay"), default=None)
        self._history: deque[tuple[float, NDArray[Any]]] = deque()
        self._masks: dict[tuple[int, int, float], NDArray[np.float32]] = {}
        self._cycles = 0
        self._hold_cycles = 0
        self._false_cycles = 0

    # ------------------------------------------------------------ render side
    def render_overrides(self, t: float) -> dict[str, list[float]]:
        """Renderer keyword overrides at ``t``: ``gains`` and/or ``focus_m`` per camera."""
        out: dict[str, list[float]] = {}
        for s in self.specs:
            if not s.active(t) or s.camera is None:
                continue
            if s.kind == "gain":
                g = out.setdefault("gains", list(self.gains))
                g[s.camera] *= s.params["factor"]
            elif s.kind == "defocus":
                assert self.focus_m is not None or "focus_m" in s.params
                f = out.setdefault("focus_m", list(self.focus_m or [math.nan] * self.n_cameras))
                f[s.camera] = s.params.get("focus_m", 2.5 * (self.focus_m or [1.0] * 99)[s.camera])
        return out

    # ------------------------------------------------------------- frame side
    def apply(
        self,
        t: float,
        images: NDArray[Any],
        stamps: Sequence[float] | NDArray[Any] | None = None,
    ) -> tuple[NDArray[Any] | None, NDArray[np.float64]]:
        """The stack (or None) and per-camera stamps the cameras deliver at ``t``.

        ``images`` (n, H, W) is the clean render; it is never written (a faulty stack is a
        copy). ``stamps`` defaults to ``t`` for every camera.
        """
        imgs = np.asarray(images)
        n = imgs.shape[0]
        st = np.full(n, float(t)) if stamps is None else np.array(stamps, dtype=np.float64)
        out = imgs.astype(np.float32) if self.float_stack else imgs
        copied = self.float_stack
        if self._max_delay is not None:  # keep just enough past frames for the delay
            self._history.append((float(t), out if copied else out.copy()))
            while len(self._history) > 1 and self._history[1][0] <= t - self._max_delay - 1e-9:
                self._history.popleft()

        def writable() -> NDArray[Any]:
            nonlocal out, copied
            if not copied:
                out, copied = out.copy(), True
            return out

        full = 65535.0 if out.dtype == np.uint16 else 255.0
        # stack-level faults first (they decide which stack, if any, is delivered), then the
        # per-camera ones on top
        order = sorted(range(len(self.specs)), key=lambda i: self.specs[i].camera is not None)
        for idx in order:
            s = self.specs[idx]
            if not s.active(t):
                continue
            c = s.camera
            k = s.kind
            if k == "delay":
                t_want = t - s.params["s"]
                old = [(ti, im) for ti, im in self._history if ti <= t_want + 1e-9]
                if not old:
                    return None, st
                ti, im = old[-1]
                out, copied = im.copy(), True
                st = np.full(n, ti)
            elif k == "drop":
                if self.rng.random() < s.params["p"]:
                    return None, st
            elif k == "dead":
                return None, st
            elif c is None:
                continue
            elif k == "stale":
                if idx not in self._held:
                    base = self._last[c] if self._last is not None else out[c]
                    stamp = self._last_stamps[c] if self._last_stamps is not None else st[c]
                    self._held[idx] = (np.array(base, copy=True), float(stamp))
                frame, stamp = self._held[idx]
                writable()[c] = frame
                st[c] = stamp
            elif k == "freeze":
                if idx not in self._held:
                    self._held[idx] = (np.array(out[c], copy=True), float(t))
                writable()[c] = self._held[idx][0]
            elif k == "black":
                writable()[c] = 0
            elif k == "saturate":
                writable()[c] = full
            elif k == "obstruct":
                w = writable()
                mask = self._mask(w.shape[1:], s.params["fraction"])
                dark = 0.04 * full
                w[c] = (w[c] * (1.0 - mask) + dark * mask).astype(w.dtype)
            elif k == "desync":
                st[c] -= s.params["offset"]
            elif k == "nan":
                w = writable()
                frac = s.params["fraction"]
                hit = self.rng.random(w.shape[1:]) < frac
                if not hit.any():
                    hit.flat[self.rng.integers(hit.size)] = True
                w[c][hit] = np.nan
        self._last, self._last_stamps = out, st.copy()
        return out, st

    def _mask(self, shape: tuple[int, ...], fraction: float) -> NDArray[np.float32]:
        """A soft dark blob covering ``fraction`` of the frame (a thumb or a leaf on the lens:
        far out of focus, so its edge is a wide ramp)."""
        h, w = int(shape[0]), int(shape[1])
        key = (h, w, fraction)
        if key not in self._masks:
            # an ellipse centred low on the frame with area fraction * h * w, blurred
            yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
            a = math.sqrt(fraction) * w / math.sqrt(math.pi) * 1.25
            b = math.sqrt(fraction) * h / math.sqrt(math.pi) * 1.25
            m = (((xx - w / 2) / a) ** 2 + ((yy - 0.6 * h) / b) ** 2 <= 1.0).astype(np.float32)
            sigma = max(1.0, 0.05 * min(h, w))
            m = cv2.GaussianBlur(m, (0, 0), sigma)
            self._masks[key] = np.clip(m, 0.0, 1.0)
        return self._masks[key]

    # ------------------------------------------------------------ scoring
    def observe(self, result: Any) -> None:
        """Score one cycle's :class:`~focusnav.runtime.StepResult` (call after ``step``)."""
        t = float(result.t)
        state = str(result.state)
        self._cycles += 1
        stopped = state != "ok"
        self._hold_cycles += int(stopped)
        if state == "fault" and not any(s.at_s <= t for s in self.specs):
            self._false_cycles += 1
        kinds = [str(e).split(":", 1)[0] for e in result.events]
        for tr in self._tracks:
            s = tr.spec
            if t < s.at_s:
                continue
            if tr.detected_t is None:
                hit = [k for k in kinds if k in DETECTORS[s.kind]]
                if hit:
                    tr.detected_t, tr.detector = t, hit[0]
            if tr.stop_t is None and stopped and float(result.command.v) == 0.0:
                tr.stop_t = t
            if tr.detected_t is not None and state == "fault":
                tr.latched = True

    def report(self) -> list[dict[str, Any]]:
        """One entry per injected fault: ``kind``, ``camera``, ``at_s``, ``detected``,
        ``detector`` (the monitor's fault kind that caught it, see :data:`DETECTORS`),
        ``time_to_stop_s`` (from ``at_s`` to the first cycle whose safe command was a safety
        stop, state not ``ok`` and ``v = 0``, whether a fault or an obstacle stop; None if
        never), ``latched`` (a latching fault stop followed the detection) and ``spec``."""
        out = []
        for tr in self._tracks:
            s = tr.spec
            out.append(
                {
                    "kind": s.kind,
                    "camera": s.camera,
                    "at_s": s.at_s,
                    "detected": tr.detected_t is not None,
                    "detector": tr.detector,
                    "time_to_stop_s": None if tr.stop_t is None else round(tr.stop_t - s.at_s, 6),
                    "latched": tr.latched,
                    "spec": str(s),
                }
            )
        return out

    def summary(self) -> dict[str, Any]:
        """``faults`` (the report), ``hold_stop_fraction`` (cycles the safety layer held the
        robot: state not ``ok``), ``false_stop_fraction`` (cycles in a fault stop before any
        injected fault had begun: faults with no injected cause)."""
        n = max(self._cycles, 1)
        return {
            "faults": self.report(),
            "hold_stop_fraction": self._hold_cycles / n,
            "false_stop_fraction": self._false_cycles / n,
        }
