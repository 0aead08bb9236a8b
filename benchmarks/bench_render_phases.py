"""Benchmark: where the three-camera 640x480 render spends its time, phase by phase.

Renders the benchmark scene of ``focusnav bench`` (floor, a near box, 24 chair legs, a
person) on one thread under :mod:`cProfile` and reports, per frame of three cameras, the
cumulative time of each phase of :class:`focusnav.sim.render.Renderer`:

- ``cast_ms``: ray casting and footprint-filtered texturing of the visible surfaces;
- ``cast_hidden_ms``: the second cast of the surfaces hidden behind outlines (the exact
  disocclusion fill);
- ``defocus_ms``: the layered thin-lens defocus (``filter_ms`` of it in OpenCV's
  ``filter2D``);
- ``sensor_ms``: vignetting, gain, noise, quantisation;
- ``other_ms``: the rest (depth to dioptre, layer planning outside the defocus, copies).

Usage::

    python benchmarks/bench_render_phases.py [--frames N] [--uniform-textures] [--out FILE.json]

``--uniform-textures`` gives every surface the textureless ``paint`` texture (albedo,
contrast and scale kept), so ``cast_ms`` shrinks to the cost of intersecting and shading
without texel fetches (the images change; for finding the cost, not for comparing
pictures). cProfile adds a little
overhead per Python call; the phases are C and OpenCV calls of milliseconds each, so the
split is close to the unprofiled one (``total_ms`` against ``focusnav bench``'s
``render_wall_ms``). Times are wall times: run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import json
import os
import pstats
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from focusnav.rig import Rig
from focusnav.sim.primitives import Scene
from focusnav.sim.render._bench import bench_scene
from focusnav.sim.render._renderer import Renderer

#: phase name -> (file suffix, names of the functions whose cumulative time it is)
PHASES = {
    "cast_ms": ("_renderer.py", ("cast",)),
    "cast_hidden_ms": ("_renderer.py", ("cast_hidden",)),
    "defocus_ms": ("_defocus.py", ("defocus",)),
    "sensor_ms": ("sensor.py", ("noise", "expose_camera")),
}


def _cumulative(stats: pstats.Stats, match: Callable[[str, str], bool]) -> float:
    """Cumulative seconds of the functions whose ``(file, name)`` ``match``."""
    items = stats.stats.items()  # type: ignore[attr-defined]
    return float(sum(row[3] for (file, _line, func), row in items if match(file, func)))


def _named(suffix: str, names: tuple[str, ...]) -> Callable[[str, str], bool]:
    return lambda file, func: func in names and file.endswith(suffix)


def _textureless(scene: Scene) -> Scene:
    """``scene`` with every surface's texture replaced by the textureless ``paint``."""
    prims = tuple(
        dataclasses.replace(p, material=dataclasses.replace(p.material, texture="paint"))
        for p in scene.primitives
    )
    return dataclasses.replace(scene, primitives=prims)


def phases(frames: int = 5, uniform_textures: bool = False) -> dict[str, Any]:
    """Per-frame milliseconds of each render phase (see the module docstring)."""
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        renderer = Renderer(Rig(), threads=1, reuse_static=False)
        scene = _textureless(bench_scene()) if uniform_textures else bench_scene()

        def one() -> None:
            renderer.render(scene, (0, 0, 0), rng=np.random.default_rng(0))

        one()  # warm-up: texture atlas, kernel caches
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.enable()
        for _ in range(frames):
            one()
        prof.disable()
        wall = (time.perf_counter() - t0) / frames * 1e3
    finally:
        cv2.setNumThreads(threads)
    stats = pstats.Stats(prof)
    out: dict[str, Any] = {"frames": frames, "uniform_textures": uniform_textures}
    total = _cumulative(stats, _named("_renderer.py", ("render",))) / frames * 1e3
    named = 0.0
    for key, (suffix, names) in PHASES.items():
        ms = _cumulative(stats, _named(suffix, names)) / frames * 1e3
        out[key] = round(ms, 2)
        named += ms
    filter_s = _cumulative(stats, lambda _file, func: "filter2D" in func)
    out["filter_ms"] = round(filter_s / frames * 1e3, 2)
    out["other_ms"] = round(total - named, 2)
    out["total_ms"] = round(total, 2)
    out["wall_ms_profiled"] = round(wall, 2)
    out["load_average"] = round(os.getloadavg()[0], 2)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=5, help="frames profiled (default 5)")
    p.add_argument(
        "--uniform-textures",
        action="store_true",
        help="one constant texture everywhere (cost without texture fetches)",
    )
    p.add_argument("--out", type=Path, help="also write the JSON to this file")
    args = p.parse_args(argv)
    if args.frames < 1:
        p.error(f"--frames: expected a positive integer, got {args.frames}")
    text = json.dumps(phases(args.frames, args.uniform_textures), indent=2)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
