"""``focusnav rig``: the rig calculator (what a bare floor reads with given optics and mount)."""

from __future__ import annotations

import argparse
import json
import math
import re
from typing import Any

from focusnav._util import ConfigError, InputError
from focusnav.perception._depth import _MIN_REGION
from focusnav.rig import Rig

__all__ = ["register", "run"]

# Rig field -> the option that sets it (for error messages).
_OPTION = {
    "focal_length_m": "--focal-length",
    "f_number": "--f-number",
    "sensor_width_m": "--sensor",
    "sensor_height_m": "--sensor",
    "width_px": "--resolution",
    "height_px": "--resolution",
    "focus_m": "--focus",
    "height_m": "--height",
    "pitch_deg": "--pitch",
    "grid": "--grid",
}


def register(subparsers: Any) -> None:
    d = Rig()
    p = subparsers.add_parser(
        "rig",
        help="predict crossovers and the bare floor's label and margin per depth-map row",
        description=(
            "Rig calculator: from lens, sensor, mount and focus settings, print the "
            "crossover distances, the floor's axial depth per depth-map row, the label and "
            "margin a bare textured floor should get there, and the camera heights and "
            "pitches that give the paper's pattern (far rows above two medium rows). "
            "Defaults: the paper's rig (12 mm lenses at f/1.4 focused at 0.4, 1 and 2 m, "
            "0.82 m high, pitched 35 degrees down)."
        ),
    )
    p.add_argument(
        "--focal-length",
        metavar="MM",
        default=None,
        help=f"lens focal length in mm (default {d.focal_length_m * 1e3:g})",
    )
    p.add_argument(
        "--f-number",
        metavar="N",
        default=None,
        help=f"lens f-number, all cameras (default {d.f_number:g})",
    )
    p.add_argument(
        "--sensor",
        metavar="WxH",
        default=None,
        help=f"sensor size in mm (default {d.sensor_width_m * 1e3:g}x{d.sensor_height_m * 1e3:g})",
    )
    p.add_argument(
        "--resolution",
        metavar="WxH",
        default=None,
        help=f"delivered image size in px (default {d.width_px}x{d.height_px})",
    )
    p.add_argument(
        "--focus",
        metavar="S1,S2,...",
        default=None,
        help="focus distances in m, nearest first (default "
        + ",".join(f"{s:g}" for s in d.focus_m)
        + ")",
    )
    p.add_argument(
        "--height",
        metavar="M",
        default=None,
        help=f"camera height above the floor in m (default {d.height_m:g})",
    )
    p.add_argument(
        "--pitch",
        metavar="DEG",
        default=None,
        help=f"downward pitch in degrees (default {d.pitch_deg:g})",
    )
    p.add_argument(
        "--grid",
        metavar="ROWSxCOLS",
        default=None,
        help=f"depth-map grid (default {d.grid[0]}x{d.grid[1]})",
    )
    p.add_argument(
        "--min-margin",
        metavar="R",
        default="1.0",
        help="margin every row must reach for the height/pitch ranges (default 1.0; "
        "depth_map's UNKNOWN threshold is 1.03)",
    )
    p.add_argument("--json", action="store_true", help="print machine-readable JSON on stdout")
    p.set_defaults(func=run)


def _number(option: str, text: str, *, positive: bool = True) -> float:
    try:
        x = float(text)
    except ValueError:
        raise InputError(f"{option}: expected a number, got {text!r}") from None
    if not math.isfinite(x) or (positive and x <= 0):
        what = "a positive finite number" if positive else "a finite number"
        raise InputError(f"{option}: expected {what}, got {text!r}")
    return x


def _pair(option: str, text: str, *, integer: bool, what: str) -> tuple[float, float]:
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*[xX]\s*([0-9.eE+-]+)\s*", text)
    if m is None:
        raise InputError(f"{option}: expected {what}, got {text!r}")
    out = []
    for part in m.groups():
        if integer:
            if not re.fullmatch(r"[0-9]+", part) or int(part) < 1:
                raise InputError(f"{option}: expected {what} (positive integers), got {text!r}")
            out.append(float(int(part)))
        else:
            out.append(_number(option, part))
    return out[0], out[1]


def build_rig(args: argparse.Namespace) -> Rig:
    """The :class:`Rig` the options describe; errors name the option."""
    kw: dict[str, Any] = {}
    if args.focal_length is not None:
        kw["focal_length_m"] = _number("--focal-length", args.focal_length) * 1e-3
    if args.f_number is not None:
        kw["f_number"] = _number("--f-number", args.f_number)
    if args.sensor is not None:
        w, h = _pair("--sensor", args.sensor, integer=False, what="WxH in mm, e.g. 8.8x6.6")
        kw["sensor_width_m"], kw["sensor_height_m"] = w * 1e-3, h * 1e-3
    if args.resolution is not None:
        w, h = _pair("--resolution", args.resolution, integer=True, what="WxH in px, e.g. 640x480")
        kw["width_px"], kw["height_px"] = int(w), int(h)
    if args.focus is not None:
        parts = [p for p in args.focus.split(",")]
        kw["focus_m"] = tuple(_number("--focus", p.strip()) for p in parts)
    if args.height is not None:
        kw["height_m"] = _number("--height", args.height)
    if args.pitch is not None:
        kw["pitch_deg"] = _number("--pitch", args.pitch, positive=False)
    if args.grid is not None:
        r, c = _pair("--grid", args.grid, integer=True, what="ROWSxCOLS, e.g. 5x8")
        kw["grid"] = (int(r), int(c))
    try:
        rig = Rig(**kw)
    except ConfigError as exc:
        msg = str(exc)
        m = re.match(r"Rig\.(\w+)", msg)
        option = _OPTION.get(m.group(1), "rig") if m else "rig"
        if "do not fit" in msg:  # a grid finer than the pixels: both options are to blame
            option = "--resolution/--grid"
        raise InputError(f"{option}: {msg}") from None
    rows, cols = rig.grid
    if rig.height_px < _MIN_REGION * rows or rig.width_px < _MIN_REGION * cols:
        raise InputError(
            f"--resolution/--grid: {rig.width_px}x{rig.height_px} px in a {rows}x{cols} grid "
            f"leaves regions under {_MIN_REGION} x {_MIN_REGION} px, which focusnav.depth_map "
            f"refuses (needs at least {_MIN_REGION * cols}x{_MIN_REGION * rows} px)"
        )
    return rig


def report(rig: Rig, *, min_margin: float = 1.0) -> dict[str, Any]:
    """Everything ``focusnav rig --json`` prints, as a dict."""
    pred = rig.floor_prediction()
    out: dict[str, Any] = pred.to_dict()
    try:
        boundary: float | None = rig.boundary_height_m()
    except ConfigError:
        boundary = None
    hr = rig.height_range_m(min_margin=min_margin)
    pr = rig.pitch_range_deg(min_margin=min_margin)
    out["paper_pattern"] = {
        "labels": list(rig.paper_pattern()),
        "matches": [int(x) for x in pred.labels] == list(rig.paper_pattern()),
        "min_margin": min_margin,
        "height_range_m": None if hr is None else list(hr),
        "pitch_range_deg": None if pr is None else list(pr),
        "boundary_height_m": boundary,
    }
    out["rig"] = {
        "focal_length_m": rig.focal_length_m,
        "f_number": rig.f_number,
        "sensor_m": [rig.sensor_width_m, rig.sensor_height_m],
        "resolution_px": [rig.width_px, rig.height_px],
        "focus_m": list(rig.focus_m),
        "height_m": rig.height_m,
        "pitch_deg": rig.pitch_deg,
        "grid": list(rig.grid),
        "blur_px_per_dioptre": [
            float(rig.blur_px(1.0 / (1.0 / s + 1.0), i)) for i, s in enumerate(rig.focus_m)
        ],
    }
    return out


def _label_name(label: int, n: int) -> str:
    if label < 0:
        return "- (no floor)"
    if label == 0:
        return "0 far"
    if label == n - 1:
        return f"{label} close"
    if n == 3:
        return "1 medium"
    return f"{label}"


def _letters(labels: list[int], n: int) -> str:
    if n == 3:
        return "".join({0: "F", 1: "M", 2: "C"}.get(x, "?") for x in labels)
    return ",".join("?" if x < 0 else str(x) for x in labels)


def _text(rig: Rig, rep: dict[str, Any]) -> str:
    n = rig.n_cameras
    focus = " / ".join(f"{s:g}" for s in rig.focus_m)
    lines = [
        f"rig: {rig.focal_length_m * 1e3:g} mm f/{rig.f_number:g}, sensor "
        f"{rig.sensor_width_m * 1e3:g} x {rig.sensor_height_m * 1e3:g} mm at "
        f"{rig.width_px}x{rig.height_px} px, focus {focus} m, height {rig.height_m:g} m, "
        f"pitch {rig.pitch_deg:g} deg, grid {rig.grid[0]}x{rig.grid[1]}",
        "crossovers: "
        + ", ".join(
            f"{c:.3f} m ({n - 1 - i}|{n - 2 - i})" for i, c in enumerate(rep["crossovers_m"])
        ),
        "",
        "row  image rows   floor depth (m)    label          margin",
    ]
    for r, (start, stop) in enumerate(rep["floor_image_rows"]):
        near, far = rep["floor_depth_m"][r]
        depth = (
            "no floor"
            if near is None
            else f"{near:6.3f} - " + ("horizon" if far is None else f"{far:.3f}")
        )
        margin = rep["floor_margin"][r]
        note = ""
        if rep["floor_ambiguous"][r]:
            inside = [c for c in rep["crossovers_m"] if near < c < (far or math.inf)]
            note = "  * crossover " + ", ".join(f"{c:.3f} m" for c in inside) + " inside the row"
        name = _label_name(rep["floor_labels"][r], n)
        lines.append(
            f"{r:3d}  {start:4d}-{stop:<5d}  {depth:<17s}  {name:<13s}"
            f"  {'-' if margin is None else f'{margin:.3f}':>6s}{note}"
        )
    pp = rep["paper_pattern"]
    lines += [
        "",
        f"floor reads {_letters(rep['floor_labels'], n)} (top to bottom); the paper's pattern "
        f"is {_letters(pp['labels'], n)}: " + ("yes" if pp["matches"] else "no"),
    ]
    mm = "" if pp["min_margin"] == 1.0 else f", every margin >= {pp['min_margin']:g}"
    hr, pr = pp["height_range_m"], pp["pitch_range_deg"]
    lines.append(
        f"paper's pattern at pitch {rig.pitch_deg:g} deg{mm}: "
        + ("no height" if hr is None else f"height {hr[0]:.3f}-{hr[1]:.3f} m")
        + (
            ""
            if pp["boundary_height_m"] is None or hr is None
            else f" (crossover on the row boundary at {pp['boundary_height_m']:.3f} m)"
        )
    )
    lines.append(
        f"paper's pattern at height {rig.height_m:g} m{mm}: "
        + ("no pitch" if pr is None else f"pitch {pr[0]:.1f}-{pr[1]:.1f} deg")
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    rig = build_rig(args)
    mm = _number("--min-margin", args.min_margin)
    if mm < 1.0:
        raise InputError(f"--min-margin: expected a ratio >= 1, got {args.min_margin!r}")
    rep = report(rig, min_margin=mm)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print(_text(rig, rep))
    return 0
