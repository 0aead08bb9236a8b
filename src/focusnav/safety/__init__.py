"""focusnav.safety: the safety layer between the controller and the actuator.

Public names: :class:`SafetyMonitor`, :class:`SafetyConfig`, :class:`StoppingBudget`,
:class:`SafetyEvent`, :class:`Decision`, :func:`clamp_command`,
:func:`expected_floor_labels`, :data:`FAULT_KINDS`.

This is research software, not a safety-rated controller: a real robot must also have a
hardware emergency stop and an independent, rated means of stopping.
"""

from focusnav.safety._config import SafetyConfig, StoppingBudget
from focusnav.safety._floor import expected_floor_labels
from focusnav.safety._monitor import (
    FAULT_KINDS,
    Decision,
    SafetyEvent,
    SafetyMonitor,
    clamp_command,
)

__all__ = [
    "FAULT_KINDS",
    "Decision",
    "SafetyConfig",
    "SafetyEvent",
    "SafetyMonitor",
    "StoppingBudget",
    "clamp_command",
    "expected_floor_labels",
]
