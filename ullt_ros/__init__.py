"""ullt_ros: real-time unsteady lifting-line loads and LEV warnings for oscillating wings.

The physics core (``geometry``, ``theodorsen``, ``kernel``, ``motion``, ``ullt``) imports no ROS.
"""
from .conventions import CONVENTIONS, LESP_CRITICAL_PAPER
from .geometry import Wing
from .motion import Motion, flap, heave, heave_shape, pitch
from .theodorsen import section_response, theodorsen_c
from .ullt import Solution, ULLTSolver, default_stations

__all__ = ["CONVENTIONS", "LESP_CRITICAL_PAPER", "Wing", "Motion", "heave", "pitch", "flap",
           "heave_shape", "section_response", "theodorsen_c", "ULLTSolver", "Solution",
           "default_stations"]
