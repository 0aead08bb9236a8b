"""The floor's expected labels per depth-map row, for the floor self-test."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from focusnav.rig import Rig

__all__ = ["expected_floor_labels"]


def expected_floor_labels(rig: Rig) -> tuple[int, ...]:
    """Label of a bare floor per depth-map row, top to bottom.

    Uses the rig calculator's prediction when the rig offers one (``Rig.floor_labels``);
    otherwise the floor geometry of DESIGN §4 at each grid row's centre: axial depth
    ``z = h / (sin(theta) + y_n cos(theta))`` (``y_n`` the row's normalised image coordinate,
    positive down, through the middle camera), labelled by the crossovers. Rows that do not
    see the floor (above the horizon) read far (0).
    """
    method = getattr(rig, "floor_labels", None)
    if callable(method):
        labels = method()  # -1 where the row sees no floor: far, as documented above
        return tuple(max(int(x), 0) for x in labels)
    rows, _ = rig.grid
    h_px = rig.height_px
    cam = rig.n_cameras // 2
    f_px = rig.focal_px(cam)
    theta = rig.pitch_rad
    crossovers = rig.crossovers_m()
    n = rig.n_cameras
    out = []
    for r in range(rows):
        top, bottom = r * h_px // rows, (r + 1) * h_px // rows
        v = (top + bottom - 1) / 2.0
        y_n = (v - (h_px - 1) / 2.0) / f_px
        denom = math.sin(theta) + y_n * math.cos(theta)
        z = math.inf if denom <= 0 else rig.height_m / denom
        k = sum(1 for c in crossovers if z >= c)
        out.append(n - 1 - k)
    return tuple(out)
