"""The simulator: worlds, the Nomad 150, people, scenarios, the closed loop and metrics.

Public names: :class:`World`, :class:`WorldBuilder` (with :class:`PersonSpec`,
:class:`CrowdSpec`, :class:`RingSpec` and :class:`Material`), :func:`world_from_dict`,
:class:`Nomad150`, :class:`Scenario`, :func:`load_scenario`, :func:`list_scenarios`,
:func:`simulate`, :class:`SimResult`, :func:`write_report`, :data:`FRAMES_MODEL` (with
:func:`stored_frames_model`). The
renderer lives in :mod:`focusnav.sim.render`, the sensor model in :mod:`focusnav.sim.sensor`.
"""

from __future__ import annotations

from typing import Any

from focusnav.sim.primitives import Material
from focusnav.sim.robot import Nomad150
from focusnav.sim.scenarios import Scenario, list_scenarios, load_scenario
from focusnav.sim.world import CrowdSpec, PersonSpec, RingSpec, World, WorldBuilder, world_from_dict

#: The version of the simulator's episodes: raised whenever a change of its defaults (the
#: renderer, the robot's physics, the people) changes the frames or the metrics of the
#: same scenario, seed and settings. Every run's metrics carry it; a sweep stores it with
#: each episode and will not resume a store of another version (that would mix two
#: simulators' episodes in one table).
#: 1: until 2026-12-21 (commit 7cfbb37 and before).
#: 2: the "summed" disocclusion fill (``render.fill_occlusion=over`` brings back the first
#: fill, not model 1: the rest changed too), speeds integrated along their acceleration
#: ramps, approachers kept to their area.
#: 3: people no longer walk through walls, furniture and plants, nor off dropoffs
#: (:class:`focusnav.sim.people.Footing`); crowds and waypoints drawn where one can stand.
FRAMES_MODEL = 3


def stored_frames_model(value: Any) -> int:
    """The frames model a stored result names, as an int: 1 when it names none (``None``,
    a NaN from a table, or missing), since only model 1's results were stored without it."""
    if value is None or (isinstance(value, float) and value != value):
        return 1
    return int(value)


__all__ = [
    "FRAMES_MODEL",
    "CrowdSpec",
    "Material",
    "Nomad150",
    "PersonSpec",
    "RingSpec",
    "Scenario",
    "SimResult",
    "World",
    "WorldBuilder",
    "list_scenarios",
    "load_scenario",
    "simulate",
    "stored_frames_model",
    "world_from_dict",
    "write_report",
]


def __getattr__(name: str) -> Any:
    # the loop and the report pull in the renderer, the runtime and matplotlib: load lazily
    if name in ("simulate", "SimResult"):
        from focusnav.sim import run

        return getattr(run, name)
    if name == "write_report":
        from focusnav.sim.report import write_report

        return write_report
    raise AttributeError(f"module 'focusnav.sim' has no attribute {name!r}")
