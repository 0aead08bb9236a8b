"""Run metrics: what happened to the robot, counted as events, in SI units.

The definitions (also in the README, section "Simulator: worlds, scenarios and metrics"):

``distance_m``            path length of the robot's centre.
``mean_speed_m_s``        ``distance_m / simulated_time_s``.
``static_collisions``     contact events with static primitives (walls, furniture, risers of
                          steps up): a contact starts when the body's gap to a primitive falls
                          below :data:`CONTACT_M` and ends when it rises above twice that.
``human_contacts``        the same with people (and the joined hands of a ring).
``falls``                 the floor under the robot's centre dropped by more than
                          ``robot.fall_drop_m`` (0.05 m).
``dropoff_approaches``    the ray from the robot's centre along its heading hits a dropoff
                          edge of the level it stands on, with no wall or other static solid
                          in between, less than :data:`APPROACH_M` beyond
                          the robot's front while it drives forward; the approach lasts
                          until the nearest such edge is more than :data:`APPROACH_END_M`
                          ahead (or the robot falls); one approach at a time (a flight of
                          stairs is one). Its angle is between the heading and the edge's
                          normal (0 = head-on).
``dropoff_detections``    approaches during which the controller chose its dropoff turn
                          (``reason == "dropoff-turn"``) before the robot fell.
``false_dropoff_stops``   the controller entering its dropoff turn with no dropoff edge
                          within :data:`FALSE_WINDOW_M` of the robot's centre ahead of it.
``doorway_passes``        crossings of a doorway's gap segment by the robot's centre.
``time_stuck_s``          total length of stretches of at least :data:`STUCK_S` during which
                          the centre stayed within :data:`STUCK_M` of where the stretch began.
``min_clearance_m``       the smallest gap between the robot's body and any primitive that
                          overlaps its height range (people included), over the run.
``time_in_danger_s``      time with a person closer than :data:`DANGER_M` to the body.
``frames``                control cycles whose images reached the pipeline.
``vision_frame_rate_hz``  cycles that produced a depth map, per simulated second.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from focusnav.sim.primitives import Primitive
from focusnav.sim.robot import Nomad150, RobotState
from focusnav.sim.world import DropoffEdge, World

__all__ = [
    "APPROACH_END_M",
    "APPROACH_M",
    "CONTACT_M",
    "DANGER_M",
    "FALSE_WINDOW_M",
    "STUCK_M",
    "STUCK_S",
    "Event",
    "MetricsRecorder",
]

CONTACT_M = 0.005
APPROACH_M = 1.0
APPROACH_END_M = 1.5
FALSE_WINDOW_M = 2.0
STUCK_M = 0.1
STUCK_S = 5.0
DANGER_M = 0.2
DROPOFF_REASON = "dropoff-turn"
MAX_SAFETY_EVENTS = 50


@dataclass(frozen=True)
class Event:
    """Something that happened: ``kind`` in ``static_collision``, ``human_contact``,
    ``fall``, ``dropoff_approach``, ``dropoff_detection``, ``false_dropoff_stop``,
    ``doorway_pass``, ``safety`` (a fault or stop raised by the safety monitor)."""

    t: float
    kind: str
    x: float
    y: float
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "t": round(self.t, 4),
            "kind": self.kind,
            "x": round(self.x, 4),
            "y": round(self.y, 4),
            "detail": self.detail,
        }


def _ray_hit(px: float, py: float, hx: float, hy: float, e: DropoffEdge) -> float:
    """Distance along the ray ``p + s h`` (s >= 0) to the segment, or ``inf``."""
    ex, ey = e.x1 - e.x0, e.y1 - e.y0
    den = hx * ey - hy * ex
    if abs(den) < 1e-12:
        return math.inf
    wx, wy = e.x0 - px, e.y0 - py
    s = (wx * ey - wy * ex) / den
    u = (wx * hy - wy * hx) / den
    if s < 0 or u < 0 or u > 1:
        return math.inf
    return s


def _segments_cross(
    a: tuple[float, float], b: tuple[float, float], c: tuple[float, float], d: tuple[float, float]
) -> bool:
    def orient(p: tuple[float, float], q: tuple[float, float], r: tuple[float, float]) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    # half-open: a point exactly on the doorway line counts as on its positive side, so a
    # path through the line is counted once even when a sample lands on it
    if (orient(c, d, a) >= 0) == (orient(c, d, b) >= 0):
        return False
    return orient(a, b, c) * orient(a, b, d) <= 0


@dataclass
class _Approach:
    edge: int
    t: float
    angle_deg: float
    detected: bool = False
    fell: bool = False


@dataclass
class MetricsRecorder:
    """Accumulates the metrics of one run (feed it every physics sub-step and cycle)."""

    world: World
    robot: Nomad150
    scenario: str = ""
    seed: int = 0
    events: list[Event] = field(default_factory=list)
    distance_m: float = 0.0
    time_s: float = 0.0
    min_clearance_m: float = math.inf
    time_in_danger_s: float = 0.0
    time_stuck_s: float = 0.0
    frames: int = 0
    depth_frames: int = 0
    states: dict[str, int] = field(default_factory=dict)
    reasons: dict[str, int] = field(default_factory=dict)
    safety_counts: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.edges = self.world.dropoff_edges()
        self._solids = [p for p in self.world.primitives if p.kind != "floor"]
        self._contacts: set[tuple[str, int | str]] = set()
        self._approaches: dict[int, _Approach] = {}
        self._closed: list[_Approach] = []
        self._anchor: tuple[float, float, float] | None = None
        self._last_reason = ""
        self._false_stops = 0

    # ------------------------------------------------------------------ sub-steps
    def substep(
        self,
        t: float,
        dt: float,
        prev: tuple[float, float],
        state: RobotState,
        statics: Sequence[Primitive],
        people: Sequence[Primitive],
        fell: bool,
    ) -> None:
        """Account for one physics sub-step ending at time ``t`` (s) after ``dt`` (s)."""
        r = self.robot.radius_m
        x, y = state.x, state.y
        self.time_s = t
        self.distance_m += math.hypot(x - prev[0], y - prev[1])
        lo, hi = state.base_z + self.robot.step_tolerance_m, state.base_z + self.robot.body_height_m
        now: set[tuple[str, int | str]] = set()
        person_gap = math.inf
        for group, prims in (("static", statics), ("person", people)):
            for i, p in enumerate(prims):
                if p.z1 <= lo or p.z0 >= hi:
                    continue
                gap = max(p.distance_xy(x, y) - r, 0.0)
                if gap < self.min_clearance_m:
                    self.min_clearance_m = gap
                if group == "person":
                    person_gap = min(person_gap, gap)
                key: tuple[str, int | str] = (group, id(p) if group == "static" else (p.name or i))
                was = key in self._contacts
                if gap < CONTACT_M or (was and gap < 2 * CONTACT_M):
                    now.add(key)
                    if not was:
                        kind = "static_collision" if group == "static" else "human_contact"
                        self.events.append(Event(t, kind, x, y, p.name))
        self._contacts = now
        if person_gap < DANGER_M:
            self.time_in_danger_s += dt
        for d in self.world.doorways:
            if _segments_cross(prev, (x, y), (d.x0, d.y0), (d.x1, d.y1)):
                self.events.append(Event(t, "doorway_pass", x, y, d.name))
        # stuck: stretches of >= STUCK_S within STUCK_M of their start
        if self._anchor is None or math.hypot(x - self._anchor[0], y - self._anchor[1]) > STUCK_M:
            self._close_stuck(t)
            self._anchor = (x, y, t)
        # dropoff approaches: one at a time, to the nearest edge ahead on the robot's level
        # (a flight of stairs is many edges but one approach)
        hx, hy = math.cos(state.yaw), math.sin(state.yaw)
        ahead, nearest = math.inf, -1
        for k, e in enumerate(self.edges):
            if abs(e.z_m - state.base_z) > 0.03 or e.signed_offset(x, y) > 0:
                continue  # another level, or already beyond the edge
            dist = _ray_hit(x, y, hx, hy, e) - r
            if dist < ahead and (
                dist > APPROACH_END_M or not self._walled(x, y, hx, hy, dist + r, state)
            ):
                ahead, nearest = dist, k
        if not self._approaches:
            if ahead < APPROACH_M and state.v > 0 and not state.fallen:
                e = self.edges[nearest]
                cosang = max(-1.0, min(1.0, hx * e.nx + hy * e.ny))
                a = _Approach(nearest, t, math.degrees(math.acos(cosang)))
                self._approaches[0] = a
                self.events.append(Event(t, "dropoff_approach", x, y, f"{a.angle_deg:.0f} deg"))
        elif ahead > APPROACH_END_M and not fell:
            self._closed.append(self._approaches.pop(0))
        if fell:
            self.events.append(Event(t, "fall", x, y))
            for k in list(self._approaches):
                a = self._approaches.pop(k)
                a.fell = True
                self._closed.append(a)

    def _walled(
        self, x: float, y: float, hx: float, hy: float, s: float, state: RobotState
    ) -> bool:
        """Whether a static solid stands on the ray within ``s`` metres (an edge behind a wall)."""
        lo, hi = state.base_z + self.robot.step_tolerance_m, state.base_z + self.robot.body_height_m
        n = max(int(s / 0.05), 1)
        for p in self._solids:
            if p.z1 <= lo or p.z0 >= hi:
                continue
            if any(
                p.distance_xy(x + hx * s * i / n, y + hy * s * i / n) == 0.0
                for i in range(1, n + 1)
            ):
                return True
        return False

    def _close_stuck(self, t: float) -> None:
        if self._anchor is not None and t - self._anchor[2] >= STUCK_S:
            self.time_stuck_s += t - self._anchor[2]

    # --------------------------------------------------------------------- cycles
    def cycle(
        self,
        t: float,
        state: RobotState,
        *,
        got_frame: bool,
        got_depth: bool,
        reason: str | None,
        pipeline_state: str,
        safety_events: tuple[str, ...] = (),
    ) -> None:
        """Account for one control cycle at time ``t``: the pipeline's outcome.

        ``safety_events`` (the pipeline's ``"kind: message"`` strings) are counted by kind
        and the first :data:`MAX_SAFETY_EVENTS` kept as events of kind ``safety``.
        """
        for text in safety_events:
            kind = str(text).split(":", 1)[0].strip()
            self.safety_counts[kind] = self.safety_counts.get(kind, 0) + 1
            if sum(self.safety_counts.values()) <= MAX_SAFETY_EVENTS:
                self.events.append(Event(t, "safety", state.x, state.y, str(text)))
        self.frames += int(got_frame)
        self.depth_frames += int(got_depth)
        self.states[pipeline_state] = self.states.get(pipeline_state, 0) + 1
        reason = reason or ""
        if reason:
            self.reasons[reason] = self.reasons.get(reason, 0) + 1
        entering = reason == DROPOFF_REASON and self._last_reason != DROPOFF_REASON
        self._last_reason = reason
        if reason == DROPOFF_REASON:
            for a in self._approaches.values():
                if not a.detected:
                    a.detected = True
                    self.events.append(Event(t, "dropoff_detection", state.x, state.y))
        if entering and not self._dropoff_ahead(state):
            self._false_stops += 1
            self.events.append(Event(t, "false_dropoff_stop", state.x, state.y))

    def _dropoff_ahead(self, state: RobotState) -> bool:
        hx, hy = math.cos(state.yaw), math.sin(state.yaw)
        for e in self.edges:
            if e.distance(state.x, state.y) > FALSE_WINDOW_M:
                continue
            # any point of the edge within the window in front of the robot
            for f in (0.0, 0.25, 0.5, 0.75, 1.0):
                px, py = e.x0 + f * (e.x1 - e.x0), e.y0 + f * (e.y1 - e.y0)
                dx, dy = px - state.x, py - state.y
                if math.hypot(dx, dy) <= FALSE_WINDOW_M and dx * hx + dy * hy > 0:
                    return True
            # the closest point of a long edge
            ex, ey = e.x1 - e.x0, e.y1 - e.y0
            L2 = ex * ex + ey * ey
            u = (
                min(max(((state.x - e.x0) * ex + (state.y - e.y0) * ey) / L2, 0.0), 1.0)
                if L2
                else 0.0
            )
            dx, dy = e.x0 + u * ex - state.x, e.y0 + u * ey - state.y
            if dx * hx + dy * hy > 0:
                return True
        return False

    # -------------------------------------------------------------------- results
    def count(self, kind: str) -> int:
        return sum(1 for e in self.events if e.kind == kind)

    def result(self, *, wall_time_s: float, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        """The metrics object (JSON-ready; see the module docstring for definitions)."""
        self._close_stuck(self.time_s)
        self._anchor = None
        approaches = self._closed + list(self._approaches.values())
        approaches.sort(key=lambda a: a.t)
        T = self.time_s
        hours = T / 3600.0

        def per_h(n: int) -> float | None:
            return round(n / hours, 3) if hours > 0 else None

        sc, hc, falls = (
            self.count("static_collision"),
            self.count("human_contact"),
            self.count("fall"),
        )
        det = sum(1 for a in approaches if a.detected)
        out: dict[str, Any] = {
            "scenario": self.scenario,
            "seed": self.seed,
            "simulated_time_s": round(T, 6),
            "distance_m": round(self.distance_m, 6),
            "mean_speed_m_s": round(self.distance_m / T, 6) if T > 0 else 0.0,
            "static_collisions": sc,
            "human_contacts": hc,
            "falls": falls,
            "dropoff_approaches": len(approaches),
            "dropoff_detections": det,
            "dropoff_detection_rate": round(det / len(approaches), 4) if approaches else None,
            "dropoff_approach_angles_deg": [round(a.angle_deg, 1) for a in approaches],
            "false_dropoff_stops": self._false_stops,
            "doorway_passes": self.count("doorway_pass"),
            "time_stuck_s": round(self.time_stuck_s, 6),
            "min_clearance_m": round(self.min_clearance_m, 6)
            if math.isfinite(self.min_clearance_m)
            else None,
            "time_in_danger_s": round(self.time_in_danger_s, 6),
            "frames": self.frames,
            "vision_frame_rate_hz": round(self.depth_frames / T, 6) if T > 0 else 0.0,
            "static_collisions_per_h": per_h(sc),
            "human_contacts_per_h": per_h(hc),
            "falls_per_h": per_h(falls),
            "dropoff_approaches_per_h": per_h(len(approaches)),
            "false_dropoff_stops_per_h": per_h(self._false_stops),
            "pipeline_states": dict(sorted(self.states.items())),
            "controller_reasons": dict(sorted(self.reasons.items())),
            "safety_events": dict(sorted(self.safety_counts.items())),
        }
        if extra:
            out.update(extra)
        out["wall_time_s"] = round(wall_time_s, 3)
        return out
