"""Benchmark: ``focusnav.depth_map`` on the paper's frame (640x480x3 uint8, sad, 8x5 grid).

Medians over many runs, on one core, against references timed in the same process: a
memcpy of the same bytes (the physical floor), a plain NumPy implementation and an OpenCV
composition (``cv2.absdiff`` of shifted views + region sums). Both references are checked
to return exactly our sharpness first. ``depth_map_normalised_ms`` is the same call with a
per-camera ``GainNormalisation`` (as in the live loop and replay), against
``pixel_normalised_reference_ms``: correcting every pixel in float64 first, as
``depth_map`` used to.

Usage::

    python benchmarks/bench_depth.py [--quick] [--out FILE.json]

The same numbers come from ``focusnav bench --json``. Goal: ``depth_map_ms <= 0.25`` and
``opencv_over_depth_map >= 5``. Run on an otherwise idle machine: the ratios are measured
in one process and are robust to a slow machine, the absolute times are not.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from focusnav.perception._bench import perception_bench


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--out", type=Path, help="also write the JSON to this file")
    args = p.parse_args(argv)
    result = perception_bench(quick=args.quick)
    text = json.dumps(result, indent=2)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
