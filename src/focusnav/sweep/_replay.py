"""Replaying a seed to an event and saving the camera strip of the frames before it.

The simulator is deterministic per seed, so running the same scenario, seed and
overrides up to an event's time reproduces the event; a tap on the pipeline keeps the
last few camera stacks, depth maps and controller reasons, which show what misled the
robot.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["label_text", "replay_strip", "save_strip"]

_LETTER = {2: "C", 1: "M", 0: "F", -1: "?", -2: "X"}


def label_text(labels: NDArray[Any] | None, *, n_cameras: int = 3) -> str:
    """Rows of a depth map as letters (C close, M medium, F far, ? unknown, X invalid),
    top row first, rows separated by ``/`` (e.g. ``FFFFFFFF/.../MMMMMMMM``)."""
    if labels is None:
        return "(no depth map)"
    a = np.asarray(labels)
    top = n_cameras - 1

    def letter(v: int) -> str:
        if v < 0:
            return _LETTER[v]
        if n_cameras == 3:
            return _LETTER[v]
        return "C" if v == top else ("F" if v == 0 else str(v))

    return "/".join("".join(letter(int(v)) for v in row) for row in a)


class _Tap:
    """Delegates to a pipeline and keeps the last ``keep`` cycles it saw."""

    def __init__(self, inner: Any, keep: int) -> None:
        self.inner = inner
        self.log: deque[dict[str, Any]] = deque(maxlen=keep)

    def step(self, t: float, images: Any, **kw: Any) -> Any:
        res = self.inner.step(t, images, **kw)
        labels = None if res.depth is None else np.array(res.depth.labels)
        margin = None if res.depth is None else np.array(res.depth.margin, dtype=np.float64)
        self.log.append(
            {
                "t": float(t),
                "images": None if images is None else np.array(images),
                "labels": labels,
                "margin": margin,
                "reason": "" if res.raw is None else str(res.raw.reason),
                "state": str(res.state),
                "v": float(res.command.v),
                "omega": float(res.command.omega),
            }
        )
        return res

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def save_strip(cycles: list[dict[str, Any]], path: str | Path, *, title: str) -> Path:
    """Save a PNG: one row per cycle, the cameras (nearest focus first) and the depth map."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    rows = max(1, len(cycles))
    n = max((c["images"].shape[0] for c in cycles if c["images"] is not None), default=3)
    fig, axes = plt.subplots(rows, n + 1, figsize=(3.2 * (n + 1), 2.6 * rows), squeeze=False)
    cmap = ListedColormap(["#777777", "#ffffff", "#4a78c2", "#5cb85c", "#d9534f"])
    for r, c in enumerate(cycles):
        for i in range(n):
            ax = axes[r, i]
            ax.axis("off")
            if c["images"] is not None and i < c["images"].shape[0]:
                ax.imshow(c["images"][i], cmap="gray", vmin=0, vmax=255)
            if r == 0:
                ax.set_title(
                    f"camera {i}" + (" (near)" if i == 0 else " (far)" if i == n - 1 else "")
                )
        ax = axes[r, n]
        ax.set_xticks([])
        ax.set_yticks([])
        if c["labels"] is not None:
            lab = np.asarray(c["labels"], dtype=np.int64)
            ax.imshow(np.clip(lab, -2, 2) + 2, cmap=cmap, vmin=0, vmax=4)
            for (y, x), v in np.ndenumerate(lab):
                ax.text(x, y, _LETTER.get(int(v), str(v)), ha="center", va="center", fontsize=8)
        ax.set_title(
            f"t={c['t']:.2f} s {c['reason'] or c['state']}\nv={c['v']:.2f} m/s "
            f"w={c['omega']:.2f} rad/s",
            fontsize=8,
        )
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=80)
    plt.close(fig)
    return p


def replay_strip(
    scenario: str,
    seed: int,
    params: dict[str, Any],
    t_event: float,
    out_png: str,
    *,
    kind: str = "",
    cycles: int = 3,
) -> dict[str, Any]:
    """Re-run ``scenario`` with ``seed`` and ``params`` to ``t_event`` and save the strip.

    Parameters
    ----------
    scenario : str
    seed : int
    params : dict
        The episode's overrides (as the simulator takes them).
    t_event : float, s
        Simulated time of the event.
    out_png : str
        Where to write the picture.
    kind : str
        The event's kind, to check that the replay reproduced it ("" for a typical frame).
    cycles : int
        Control cycles kept before the event.

    Returns
    -------
    info : dict
        ``png`` (path), ``reproduced`` (the event happened again at the same time),
        ``cycles`` (their times, reasons and depth maps as text).
    """
    from focusnav.sim import run as simrun
    from focusnav.sim.scenarios import load_scenario

    scen = load_scenario(scenario, overrides=params)
    tap = _Tap(simrun._build_pipeline(scen, None), keep=cycles)
    cycle = scen.robot.cycle_s
    result = simrun.simulate(
        scen,
        duration_s=t_event + cycle,
        seed=int(seed),
        pipeline=tap,
        snapshots=0,
        movie_frames=0,
    )
    reproduced = bool(kind) and any(
        e.kind == kind and abs(float(e.t) - t_event) < 1e-3 for e in result.events
    )
    kept = list(tap.log)
    title = f"{scenario} seed {seed}: {kind or 'event'} at t = {t_event:.2f} s" + (
        "" if reproduced else " (NOT reproduced by the replay)"
    )
    save_strip(kept, out_png, title=title)
    return {
        "png": str(out_png),
        "reproduced": reproduced,
        "cycles": [
            {"t": c["t"], "reason": c["reason"], "state": c["state"],
             "labels": label_text(c["labels"], n_cameras=scen.rig.n_cameras)}
            for c in kept
        ],
    }  # fmt: skip
