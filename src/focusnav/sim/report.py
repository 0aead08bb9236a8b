"""The report of a run: ``metrics.json``, a top-down plot, a camera strip, an animation.

:func:`write_report` writes into a folder:

``metrics.json``  the metrics object plus the event list.
``topdown.png``   the world from above (floors shaded by height, dropoff edges red,
                  doorways green), the robot's path, and the events marked.
``strip.png``     at a few moments: the three camera images (nearest focus first) and the
                  depth map computed from them (red close, yellow medium, blue far, grey
                  UNKNOWN, black INVALID).
``run.gif``       the run: top-down view beside the middle camera with its depth map.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from focusnav._util import InputError, check_out_dir
from focusnav.sim.primitives import Box, Cylinder, Primitive
from focusnav.sim.world import World

if TYPE_CHECKING:
    from focusnav.sim.run import SimResult

__all__ = ["REPORT_FILES", "label_colours", "prepare_out_dir", "write_report"]

# label -> RGB (0-255): close, medium, far for n = 3; UNKNOWN grey, INVALID black
_COLOURS = {
    2: (220, 50, 40),
    1: (240, 200, 40),
    0: (60, 110, 220),
    -1: (150, 150, 150),
    -2: (0, 0, 0),
}
_EVENT_STYLE = {
    "static_collision": ("X", "black", "static collision"),
    "human_contact": ("X", "magenta", "human contact"),
    "fall": ("*", "red", "fall"),
    "dropoff_detection": ("^", "darkorange", "dropoff stop (detection)"),
    "false_dropoff_stop": ("v", "purple", "false dropoff stop"),
    "dropoff_approach": (".", "orange", "dropoff approach"),
    "doorway_pass": ("|", "green", "doorway pass"),
}


def label_colours(labels: NDArray[np.integer[Any]], n_labels: int = 3) -> NDArray[np.uint8]:
    """RGB image ``(rows, cols, 3)`` of a label grid (close red ... far blue)."""
    lab = np.asarray(labels)
    out = np.zeros((*lab.shape, 3), dtype=np.uint8)
    top = n_labels - 1
    for v in np.unique(lab):
        v = int(v)
        if v < 0:
            c = _COLOURS[max(v, -2)]
        else:
            # map 0..top onto far..close
            c = _COLOURS[round(2 * v / top)] if top > 0 else _COLOURS[0]
        out[lab == v] = c
    return out


def _prim_patch(p: Primitive, **kw: Any) -> Any:
    from matplotlib.patches import Circle, Polygon

    if isinstance(p, Cylinder):
        return Circle((p.x, p.y), p.radius, **kw)
    c, s = math.cos(p.yaw), math.sin(p.yaw)
    hx, hy = p.lx / 2, p.ly / 2
    pts = [
        (p.x + c * u - s * v, p.y + s * u + c * v)
        for u, v in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))
    ]
    return Polygon(pts, closed=True, **kw)


def _floor_grey(z: float, zlo: float, zhi: float) -> tuple[float, float, float]:
    """The floor shade of height ``z``: darker is lower."""
    g = 0.55 + 0.35 * ((z - zlo) / (zhi - zlo) if zhi > zlo else 1.0)
    return (g, g, g * 0.97)


def _draw_world(ax: Any, world: World) -> None:
    floors = sorted(world.floors, key=lambda b: b.z1)
    zs = [b.z1 for b in floors]
    zlo, zhi = min(zs), max(zs)
    for b in floors:
        g = _floor_grey(b.z1, zlo, zhi)
        ax.add_patch(_prim_patch(b, facecolor=g, edgecolor="none", zorder=1))
    for p in world.obstacles:
        colour = "#6b8e23" if p.material.texture in ("bush", "grass") else "#8b5a2b"
        if p.z0 > 0.2:  # slabs (seats, table tops) drawn see-through
            ax.add_patch(_prim_patch(p, facecolor=colour, alpha=0.35, edgecolor=colour, zorder=3))
        else:
            ax.add_patch(_prim_patch(p, facecolor=colour, edgecolor="none", zorder=3))
    for e in world.dropoff_edges():
        ax.plot([e.x0, e.x1], [e.y0, e.y1], color="red", lw=2.0, zorder=4, solid_capstyle="butt")
    for d in world.doorways:
        ax.plot([d.x0, d.x1], [d.y0, d.y1], color="green", lw=1.5, ls="--", zorder=4)


def _topdown(result: SimResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    world = result.scenario.world
    x0, y0, x1, y1 = world.bounds
    w = 9.0
    h = max(3.0, min(12.0, w * (y1 - y0) / (x1 - x0))) + 0.8
    fig, ax = plt.subplots(figsize=(w, h), dpi=110)
    _draw_world(ax, world)
    xy = result.path[:, 1:3]
    end = result.final_pose
    if len(xy):
        if end is not None:  # path holds each cycle's start: the run ends one cycle later
            xy = np.vstack([xy, end[:2]])
        else:
            end = tuple(float(v) for v in result.path[-1, 1:4])  # type: ignore[assignment]
        assert end is not None
        ax.plot(xy[:, 0], xy[:, 1], color="#1f5fbf", lw=1.2, zorder=5, label="robot path")
        ax.plot(*xy[0], "o", color="#1f5fbf", ms=6, zorder=6)
        r = result.scenario.robot.radius_m
        xe, ye, yawe = end
        ax.add_patch(Circle((xe, ye), r, fill=False, edgecolor="#1f5fbf", lw=1.5, zorder=6))
        ax.plot(
            [xe, xe + r * math.cos(yawe)],
            [ye, ye + r * math.sin(yawe)],
            color="#1f5fbf",
            lw=1.5,
            zorder=6,
        )
    people = result.final_people or (result.movie[-1]["people"] if result.movie else [])
    for p in people:
        ax.add_patch(_prim_patch(p, facecolor="#d070d0", alpha=0.6, edgecolor="none", zorder=5))
    handles = [
        Line2D([], [], color="#1f5fbf", lw=1.2, label="robot path"),
        Line2D([], [], marker="o", color="#1f5fbf", ls="none", ms=6, label="start"),
        Line2D([], [], marker="o", color="#1f5fbf", mfc="none", ls="none", ms=9, label="end"),
    ]
    if people:
        t_end = result.metrics["simulated_time_s"]
        handles.append(
            Line2D(
                [],
                [],
                marker="o",
                color="#d070d0",
                alpha=0.6,
                ls="none",
                ms=8,
                label=f"people at t = {t_end:.0f} s",
            )
        )
    if world.dropoff_edges():
        handles.append(Line2D([], [], color="red", lw=2, label="dropoff or step edge"))
    if world.doorways:
        handles.append(Line2D([], [], color="green", lw=1.5, ls="--", label="doorway"))
    for kind, (marker, colour, label) in _EVENT_STYLE.items():
        ev = [e for e in result.events if e.kind == kind]
        if not ev:
            continue
        ax.scatter(
            [e.x for e in ev],
            [e.y for e in ev],
            marker=marker,
            c=colour,
            s=70 if marker != "." else 40,
            zorder=7,
            linewidths=1.0,
        )
        handles.append(
            Line2D([], [], marker=marker, color=colour, ls="none", label=f"{label} ({len(ev)})")
        )
    # the bounds, widened to the walls and floors drawn beyond them
    ext = [_extent(p) for p in (*world.floors, *world.obstacles)]
    xlo = min([x0, *(e[0] for e in ext)]) - 0.1
    ylo = min([y0, *(e[1] for e in ext)]) - 0.1
    xhi = max([x1, *(e[2] for e in ext)]) + 0.1
    yhi = max([y1, *(e[3] for e in ext)]) + 0.1
    ax.set_xlim(xlo, xhi)
    ax.set_ylim(ylo, yhi)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    m = result.metrics
    ax.set_title(
        f"{m['scenario']} seed {m['seed']}: {m['simulated_time_s']:.0f} s, "
        f"{m['distance_m']:.1f} m, "
        f"{m['static_collisions']} collisions, {m['human_contacts']} contacts, {m['falls']} falls, "
        f"{m['dropoff_detections']}/{m['dropoff_approaches']} dropoffs detected"
        + (f", {m['doorway_passes']} doorway passes" if world.doorways else ""),
        fontsize=9,
    )
    zs = sorted({b.z1 for b in world.floors})
    if len(zs) > 1:  # floor heights: a grey scale
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import ListedColormap

        greys = ListedColormap(
            [_floor_grey(z, zs[0], zs[-1]) for z in np.linspace(zs[0], zs[-1], 64)]
        )
        sm = ScalarMappable(cmap=greys, norm=plt.Normalize(zs[0], zs[-1]))
        bar = fig.colorbar(sm, ax=ax, location="bottom", fraction=0.04, pad=0.08, aspect=40)
        bar.set_label("floor height (m)", fontsize=8)
        bar.ax.tick_params(labelsize=7)
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
    )
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def _extent(p: Primitive) -> tuple[float, float, float, float]:
    """``(x0, y0, x1, y1)`` of a primitive's footprint."""
    if isinstance(p, Cylinder):
        return (p.x - p.radius, p.y - p.radius, p.x + p.radius, p.y + p.radius)
    c, s = abs(math.cos(p.yaw)), abs(math.sin(p.yaw))
    hx = (c * p.lx + s * p.ly) / 2
    hy = (s * p.lx + c * p.ly) / 2
    return (p.x - hx, p.y - hy, p.x + hx, p.y + hy)


def _strip(result: SimResult, path: Path) -> bool:
    """Write the camera strip; False (nothing written) when the run captured no moment."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    # the first of each event first, then the evenly spaced moments; at most 6 rows
    events = [s for s in result.snapshots if s.why][:4]
    even = [s for s in result.snapshots if not s.why]
    snaps = sorted(events + even[: max(6 - len(events), 0)], key=lambda s: s.t)
    if not snaps:
        return False
    n = snaps[0].images.shape[0]
    n_labels = max(n, 3)
    fig, axes = plt.subplots(
        len(snaps), n + 1, figsize=(2.6 * (n + 1), 2.1 * len(snaps)), dpi=100, squeeze=False
    )
    focus = result.scenario.rig.focus_m
    for r, s in enumerate(snaps):
        for c in range(n):
            ax = axes[r][c]
            ax.imshow(s.images[c], cmap="gray", vmin=0, vmax=255, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"camera {c} (focus {focus[c]:g} m)", fontsize=8)
            if c == 0:
                ax.set_ylabel(f"t = {s.t:.1f} s" + (f"\n{s.why}" if s.why else ""), fontsize=8)
        ax = axes[r][n]
        ax.set_xticks([])
        ax.set_yticks([])
        h_img, w_img = s.images.shape[1:]
        if s.labels is not None:
            # drawn over the image's extent, so that each cell sits beside its region
            rows, cols = s.labels.shape
            ax.imshow(
                label_colours(s.labels, n_labels),
                interpolation="nearest",
                extent=(0, w_img, h_img, 0),
            )
            for (i, j), v in np.ndenumerate(s.labels):
                ax.text(
                    (j + 0.5) * w_img / cols,
                    (i + 0.5) * h_img / rows,
                    {-1: "?", -2: "x"}.get(int(v), str(int(v))),
                    ha="center",
                    va="center",
                    fontsize=7,
                )
        else:
            ax.set_xlim(0, w_img)
            ax.set_ylim(h_img, 0)
            ax.set_aspect("equal")
            ax.text(0.5, 0.5, "no depth map", ha="center", va="center", transform=ax.transAxes)
        if r == 0:
            ax.set_title("depth map (2 close, 1 med, 0 far,\n? unknown, x invalid)", fontsize=8)
        safe = f" -> {s.safe_reason}" if s.safe_reason else ""
        ax.set_xlabel(f"{s.reason or '-'}{safe} / {s.state}", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


class _MapRaster:
    """The static top-down background as an RGB array, and world -> pixel mapping."""

    def __init__(self, world: World, *, max_w: int = 560, max_h: int = 400) -> None:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        x0, y0, x1, y1 = world.bounds
        self.bounds = world.bounds
        k = min(max_w / (x1 - x0), max_h / (y1 - y0))  # px per metre, equal aspect
        self.w, self.h = max(round(k * (x1 - x0)), 40), max(round(k * (y1 - y0)), 40)
        dpi = 100
        fig = plt.figure(figsize=(self.w / dpi, self.h / dpi), dpi=dpi)
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        _draw_world(ax, world)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("auto")
        ax.axis("off")
        fig.canvas.draw()
        buf = np.asarray(fig.canvas.buffer_rgba())  # type: ignore[attr-defined]
        self.image = np.ascontiguousarray(buf[:, :, :3])
        self.h, self.w = self.image.shape[:2]
        plt.close(fig)

    def px(self, x: float, y: float) -> tuple[int, int]:
        x0, y0, x1, y1 = self.bounds
        return (
            round((x - x0) / (x1 - x0) * (self.w - 1)),
            round((y1 - y) / (y1 - y0) * (self.h - 1)),
        )

    def scale(self) -> float:
        x0, _, x1, _ = self.bounds
        return (self.w - 1) / (x1 - x0)


def _frame(
    raster: _MapRaster, result: SimResult, i: int, trail: list[tuple[int, int]]
) -> NDArray[np.uint8]:
    import cv2

    fr = result.movie[i]
    img = raster.image.copy()
    k = raster.scale()
    for p in fr["people"]:
        if isinstance(p, Cylinder):
            cv2.circle(
                img,
                raster.px(p.x, p.y),
                max(1, round(p.radius * k)),
                (200, 90, 200),
                -1,
                cv2.LINE_AA,
            )
        elif isinstance(p, Box):
            c, s = math.cos(p.yaw), math.sin(p.yaw)
            pts = np.array(
                [
                    raster.px(p.x + c * u - s * v, p.y + s * u + c * v)
                    for u, v in (
                        (-p.lx / 2, -p.ly / 2),
                        (p.lx / 2, -p.ly / 2),
                        (p.lx / 2, p.ly / 2),
                        (-p.lx / 2, p.ly / 2),
                    )
                ],
                dtype=np.int32,
            )
            cv2.fillPoly(img, [pts], (200, 90, 200))
    if len(trail) > 1:
        cv2.polylines(img, [np.array(trail, dtype=np.int32)], False, (31, 95, 191), 1, cv2.LINE_AA)
    x, y, yaw = fr["pose"]
    r = result.scenario.robot.radius_m
    cx, cy = raster.px(x, y)
    cv2.circle(img, (cx, cy), max(2, round(r * k)), (31, 95, 191), 2, cv2.LINE_AA)
    hx, hy = raster.px(x + r * math.cos(yaw), y + r * math.sin(yaw))
    cv2.line(img, (cx, cy), (hx, hy), (31, 95, 191), 2, cv2.LINE_AA)
    # right column: the middle camera above its depth map
    cam = np.asarray(fr["image"])
    cw = _VIEW_W
    ch = round(cw * cam.shape[0] / cam.shape[1])
    view = cv2.cvtColor(cv2.resize(cam, (cw, ch), interpolation=cv2.INTER_AREA), cv2.COLOR_GRAY2RGB)
    labels = fr["labels"]
    dh = _DEPTH_H
    depth = np.full((dh, cw, 3), 40, dtype=np.uint8)
    if labels is not None:
        rows, cols = labels.shape
        depth = np.asarray(
            cv2.resize(label_colours(labels), (cw, dh), interpolation=cv2.INTER_NEAREST),
            dtype=np.uint8,
        )
        for rr in range(1, rows):
            cv2.line(depth, (0, rr * dh // rows), (cw, rr * dh // rows), (255, 255, 255), 1)
        for cc in range(1, cols):
            cv2.line(depth, (cc * cw // cols, 0), (cc * cw // cols, dh), (255, 255, 255), 1)
        for (i, j), v in np.ndenumerate(labels):
            cv2.putText(
                depth,
                {-1: "?", -2: "x"}.get(int(v), str(int(v))),
                (j * cw // cols + cw // cols // 2 - 4, i * dh // rows + dh // rows // 2 + 5),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                (0, 0, 0),
                1,
                cv2.LINE_AA,
            )
    bar = np.full((22, cw, 3), 255, dtype=np.uint8)
    text = f"t={fr['t']:.1f}s {fr['reason'] or '-'} / {fr['state']}"
    cv2.putText(bar, text, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    focus = result.scenario.rig.focus_m
    mid = len(focus) // 2  # the movie keeps the middle camera's image
    title = np.full((22, cw, 3), 255, dtype=np.uint8)
    cv2.putText(title, f"camera {mid} (focus {focus[mid]:g} m), depth map below",
                (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)  # fmt: skip
    right = np.concatenate([title, view, bar, depth], axis=0)
    H = max(img.shape[0], right.shape[0])
    left = np.full((H, img.shape[1], 3), 255, dtype=np.uint8)
    left[: img.shape[0]] = img
    col = np.full((H, cw, 3), 255, dtype=np.uint8)
    col[: right.shape[0]] = right
    sep = np.full((H, 4, 3), 255, dtype=np.uint8)
    return np.concatenate([left, sep, col], axis=1)


_VIEW_W = 320  # camera panel width in the animation (px)
_DEPTH_H = 150  # depth-map panel height (px)


def _movie(result: SimResult, path: Path, *, fps: float = 8.0) -> None:
    import imageio.v2 as imageio

    if not result.movie:
        return
    raster = _MapRaster(result.scenario.world)
    trail: list[tuple[int, int]] = []
    frames: list[Any] = []
    for i, fr in enumerate(result.movie):
        trail.append(raster.px(fr["pose"][0], fr["pose"][1]))
        frames.append(_frame(raster, result, i, trail))
    imageio.mimsave(path, frames, duration=1.0 / fps, loop=0)


#: The files a report writes (and the only ones :func:`write_report` ever removes).
REPORT_FILES = ("metrics.json", "topdown.png", "strip.png", "run.gif")


def prepare_out_dir(out: str | Path, names: Sequence[str], *, label: str = "--out") -> Path:
    """Create the folder ``out`` and check that files ``names`` can be written in it.

    Run before the work, so that a bad folder fails at once instead of after a long run.

    Parameters
    ----------
    out : str or Path
        The folder (created with its parents).
    names : sequence of str
        The file names that will be written there.
    label : str
        What to call ``out`` in errors (the command-line option).

    Raises
    ------
    InputError
        ``out`` exists and is not a folder, cannot be created or written, or holds a
        folder (or other non-file) under one of ``names``.
    """
    return check_out_dir(out, what=label, files=names)


def write_report(result: SimResult, out: str | Path, *, movie: bool = True) -> dict[str, Path]:
    """Write ``metrics.json``, ``topdown.png``, ``strip.png`` and ``run.gif`` into ``out``.

    Parameters
    ----------
    result : SimResult
        What :func:`focusnav.sim.simulate` returned.
    out : str or Path
        The report folder (created).
    movie : bool
        Write the animation.

    Returns
    -------
    dict of str to Path
        The files written.

    Raises
    ------
    InputError
        ``result`` is not a :class:`~focusnav.sim.SimResult`, or ``out`` is no folder path
        or cannot be made or written (checked before anything is written).
    """
    from focusnav.sim.run import SimResult

    if not isinstance(result, SimResult):
        raise InputError(
            f"result: expected the SimResult that focusnav.sim.simulate returned, got "
            f"{type(result).__name__}"
        )
    if not isinstance(out, str | os.PathLike):
        raise InputError(f"out: expected a folder path, got {out!r}")
    d = check_out_dir(out, what="out", files=REPORT_FILES)
    files = {"metrics": d / "metrics.json", "topdown": d / "topdown.png", "strip": d / "strip.png"}
    gif = d / "run.gif"
    if not (movie and result.movie) and gif.is_file():
        gif.unlink()  # a previous report's animation would not belong to this run
    payload = dict(result.metrics)
    payload["events"] = [e.to_dict() for e in result.events]
    files["metrics"].write_text(json.dumps(payload, indent=2) + "\n")
    _topdown(result, files["topdown"])
    if not _strip(result, files["strip"]):
        # no moment was captured (a run stopped in its first cycles, or no camera frames):
        # a previous report's strip would not belong to this run
        files["strip"].unlink(missing_ok=True)
        del files["strip"]
    if movie and result.movie:
        files["movie"] = d / "run.gif"
        _movie(result, files["movie"])
    return files
