"""focusnav: passive obstacle avoidance for mobile robots by depth from focus.

A rebuild of Nourbakhsh, Andre, Tomasi and Genesereth, "Mobile robot obstacle avoidance
via depth from focus" (Robotics and Autonomous Systems, 1997).
"""

from focusnav._util import ConfigError, FocusnavError, InputError
from focusnav.control import Command, PaperController
from focusnav.control.goal import GoalSeekingController
from focusnav.control.sonar import SonarController
from focusnav.perception import (
    INVALID,
    MEASURES,
    UNKNOWN,
    DepthMap,
    GainNormalisation,
    depth_map,
    split_rgb,
)
from focusnav.rig import Rig, blur_diameter_m
from focusnav.safety import SafetyConfig, SafetyMonitor
from focusnav.sim.run import simulate
from focusnav.sim.scenarios import list_scenarios, load_scenario
from focusnav.sim.sonar import SonarRing
from focusnav.sim.world import WorldBuilder

__version__ = "0.1.0"

__all__ = [
    "INVALID",
    "MEASURES",
    "UNKNOWN",
    "Command",
    "ConfigError",
    "DepthMap",
    "FocusnavError",
    "GainNormalisation",
    "GoalSeekingController",
    "InputError",
    "PaperController",
    "Rig",
    "SafetyConfig",
    "SafetyMonitor",
    "SonarController",
    "SonarRing",
    "WorldBuilder",
    "__version__",
    "blur_diameter_m",
    "depth_map",
    "list_scenarios",
    "load_scenario",
    "simulate",
    "split_rgb",
]
