"""Control: depth-map labels to velocity commands.

:class:`PaperController` is the reactive law of Nourbakhsh et al. (1997), section 4;
:class:`Command` is what every controller returns (``v`` m/s, ``omega`` rad/s, REP-103).
"""

from focusnav.control._command import Command
from focusnav.control._paper import (
    HOLD_RELEASE_S,
    OMEGA_GAIN,
    OMEGA_GAIN_RAD_S,
    OMEGA_MAX,
    OMEGA_MAX_RAD_S,
    V_MAX_M_S,
    V_STEP_M_S,
    PaperController,
)

__all__ = [
    "HOLD_RELEASE_S",
    "OMEGA_GAIN",
    "OMEGA_GAIN_RAD_S",
    "OMEGA_MAX",
    "OMEGA_MAX_RAD_S",
    "V_MAX_M_S",
    "V_STEP_M_S",
    "Command",
    "PaperController",
]
