"""``focusnav depth``: a coarse depth map from a focal stack of image files.

::

    focusnav depth NEAR.png MID.png FAR.png       # nearest focus first
    focusnav depth --rgb FRAME.png                # three cameras in R, G, B (R nearest)
    focusnav depth --example                      # a bundled synthetic scene
    focusnav depth ... --grid 5x8 --measure sad --json
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from focusnav._util import ConfigError, InputError
from focusnav.perception import MEASURES, DepthMap, GainNormalisation, depth_map, split_rgb

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "depth",
        help="label each grid cell close/medium/far from a focal stack",
        description=(
            "Compute the paper's coarse depth map: each grid cell is labelled with the "
            "image in which it is sharpest (n-1 = nearest focus ... 0 = farthest; for three "
            "images C close, M medium, F far), ? UNKNOWN (too little texture or margin), "
            "X INVALID (saturated, dark or non-finite pixels)."
        ),
    )
    src = p.add_mutually_exclusive_group()
    p.add_argument(
        "images",
        nargs="*",
        metavar="IMG",
        help="greyscale image files of one scene, nearest focus first (>= 2)",
    )
    src.add_argument(
        "--rgb",
        metavar="FRAME",
        help="one colour frame holding three cameras in R, G, B (R = nearest focus)",
    )
    src.add_argument(
        "--example",
        action="store_true",
        help="run on a bundled synthetic scene with known depths (needs no data)",
    )
    p.add_argument("--grid", default="5x8", metavar="ROWSxCOLS", help="grid (default 5x8)")
    p.add_argument(
        "--measure",
        default="sad",
        metavar="NAME",
        help=f"focus measure: {', '.join(MEASURES)} (default sad, the paper's)",
    )
    p.add_argument(
        "--min-margin",
        type=float,
        default=None,
        metavar="RATIO",
        help="winner/runner-up ratio below which a cell is UNKNOWN (default 1.03)",
    )
    p.add_argument(
        "--noise-sigma",
        type=float,
        default=None,
        metavar="DN",
        help="camera noise in DN setting the texture floor (default 1.0)",
    )
    p.add_argument(
        "--normalisation",
        metavar="FILE",
        help="per-camera gain normalisation (JSON from GainNormalisation.save)",
    )
    p.add_argument(
        "--calibration",
        metavar="rig.toml",
        help="calibration from focusnav calibrate (applies its gain normalisation)",
    )
    p.add_argument("--json", action="store_true", help="print the map as JSON on stdout")
    p.set_defaults(func=run)


def parse_grid(text: str) -> tuple[int, int]:
    """``"5x8"`` -> ``(5, 8)`` (rows x cols)."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m or int(m.group(1)) < 1 or int(m.group(2)) < 1:
        raise ConfigError(
            f"--grid: expected ROWSxCOLS with positive integers (e.g. 5x8), got {text!r}"
        )
    return int(m.group(1)), int(m.group(2))


def _load_stack(args: argparse.Namespace) -> tuple[list[np.ndarray], list[str], Any]:
    """Images, their names (for messages and output) and the true labels if known."""
    from focusnav.io.imagefile import read_image

    if args.example:
        if args.images:
            raise InputError("--example takes no image files")
        from focusnav.perception._example import example_stack

        stack, truth = example_stack(shape=(240, 320), seed=0)
        return list(stack), ["example near", "example medium", "example far"], truth
    if args.rgb is not None:
        if args.images:
            raise InputError("--rgb FRAME takes no other image files")
        frame = read_image(args.rgb, mode="rgb")  # Pillow: R, G, B order (not OpenCV's BGR)
        stack = split_rgb(frame, name=args.rgb)
        return list(stack), [f"{args.rgb}[R]", f"{args.rgb}[G]", f"{args.rgb}[B]"], None
    if len(args.images) < 2:
        raise InputError(
            f"expected at least 2 image files (nearest focus first), --rgb FRAME or "
            f"--example; got {len(args.images)} file(s)"
        )
    images = [read_image(p, mode="gray") for p in args.images]
    first = images[0]
    for path, im in zip(args.images[1:], images[1:], strict=True):
        if im.shape != first.shape:
            raise InputError(
                f"{path}: image is {im.shape[1]}x{im.shape[0]} pixels, expected "
                f"{first.shape[1]}x{first.shape[0]} like {args.images[0]}"
            )
        if im.dtype != first.dtype:
            raise InputError(
                f"{path}: image has {im.dtype.itemsize * 8}-bit pixels, expected "
                f"{first.dtype.itemsize * 8}-bit like {args.images[0]}"
            )
    return images, list(args.images), None


def run(args: argparse.Namespace) -> int:
    grid = parse_grid(args.grid)
    options: dict[str, float] = {}
    if args.min_margin is not None:
        options["min_margin"] = args.min_margin
    if args.noise_sigma is not None:
        options["noise_sigma"] = args.noise_sigma
    images, names, truth = _load_stack(args)
    norm = GainNormalisation.load(args.normalisation) if args.normalisation else None
    if args.calibration:
        if args.normalisation:
            raise InputError("give --calibration or --normalisation, not both")
        from focusnav.io.calibration import check_footage_size, load_calibration

        cal = load_calibration(args.calibration)
        check_footage_size(cal.size, images, what="the focal stack")
        norm = cal.normalisation
    if norm is not None and norm.n_cameras != len(images):
        opt = "--calibration" if args.calibration else "--normalisation"
        raise InputError(
            f"{opt} {args.calibration or args.normalisation!r}: made for {norm.n_cameras} "
            f"cameras, got {len(images)} images"
        )
    try:
        dm = depth_map(images, grid=grid, measure=args.measure, normalisation=norm, **options)
    except InputError as exc:
        # Translate "images[i]" into the file it came from.
        msg = re.sub(r"images\[(\d+)\]", lambda m: names[int(m.group(1))], str(exc))
        raise InputError(msg) from None
    if truth is not None and np.shape(truth) != tuple(dm.grid):
        truth = None  # the example's true depth is per cell of its own 5x8 grid
    if args.json:
        out = dm.to_dict()
        out["images"] = [str(Path(n)) if not args.example else n for n in names]
        if truth is not None:
            out["truth"] = np.asarray(truth).tolist()
        print(json.dumps(out))
    else:
        print(_text(dm, names, truth))
    return 0


def _text(dm: DepthMap, names: list[str], truth: Any) -> str:
    sym = dm.symbols()
    legend = ", ".join(
        f"{sym[k]} = {names[dm.n_images - 1 - k]}" for k in range(dm.n_images - 1, -1, -1)
    )
    lines = [str(dm), "", f"{legend}; ? unknown, X invalid"]
    lines.append(f"measure {dm.measure}, grid {dm.grid[0]}x{dm.grid[1]} (rows x cols)")
    if truth is not None:
        t = np.asarray(truth)
        ok = int((t == dm.labels).sum())
        lines.append(f"synthetic example: {ok} of {t.size} cells match the true depth")
    return "\n".join(lines)
