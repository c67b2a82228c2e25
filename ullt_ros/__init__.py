"""ullt_ros: real-time unsteady lifting-line loads and LEV warnings for oscillating wings.

Layers (each imports only the ones above it; none but ``ros`` imports ROS):

``core``        the frequency-domain physics: geometry, Theodorsen sections, Sclavounos'
                kernel, motions, the ULLT collocation solver, transfer tables
``estimation``  streaming estimation: the ``LoadEstimator`` facade and one module per strategy
``formats``     wire and file formats: CDR codecs, rosbag2 MCAP bags, the Rerun view
``pipeline``    one path for a sample: sample -> estimate -> message bytes (node and replay)
``ros``         the ROS 2 adapters: ``loads_node``, ``kinematics_sim``, parameters, diagnostics
``cli``         command-line tools: ``ullt_solve``, ``ullt_estimate``, ``ullt_replay``, demo
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: the public API, by the module that defines each name: imported on first use, so that a
#: process that needs one layer (the output process: formats) does not import them all
_EXPORTS = {
    "ullt_ros.core.conventions": ("CONVENTIONS", "LESP_CRITICAL_PAPER"),
    "ullt_ros.core.geometry": ("Wing",),
    "ullt_ros.core.motion": ("Motion", "flap", "heave", "heave_shape", "pitch"),
    "ullt_ros.core.theodorsen": ("section_response", "theodorsen_c"),
    "ullt_ros.core.ullt": ("Solution", "ULLTSolver", "default_stations"),
    "ullt_ros.estimation.estimator": ("EstimatorConfig", "LoadEstimate", "LoadEstimator",
                                      "RejectedSample", "Status"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

if TYPE_CHECKING:
    from ullt_ros.core.conventions import CONVENTIONS, LESP_CRITICAL_PAPER
    from ullt_ros.core.geometry import Wing
    from ullt_ros.core.motion import Motion, flap, heave, heave_shape, pitch
    from ullt_ros.core.theodorsen import section_response, theodorsen_c
    from ullt_ros.core.ullt import Solution, ULLTSolver, default_stations
    from ullt_ros.estimation.estimator import (EstimatorConfig, LoadEstimate, LoadEstimator,
                                               RejectedSample, Status)

__all__ = ["CONVENTIONS", "LESP_CRITICAL_PAPER", "Wing", "Motion", "heave", "pitch", "flap",
           "heave_shape", "section_response", "theodorsen_c", "ULLTSolver", "Solution",
           "default_stations", "EstimatorConfig", "LoadEstimate", "LoadEstimator",
           "RejectedSample", "Status"]


#: the layers, importable as attributes (``ullt_ros.core.geometry`` after ``import ullt_ros``,
#: as when this module imported the API eagerly)
_LAYERS = ("core", "estimation", "formats", "pipeline", "ros", "cli")


def __getattr__(name: str):
    if name in _LAYERS:
        for m in _EXPORTS:                        # (what the eager imports loaded with them)
            importlib.import_module(m)
        return importlib.import_module(f"ullt_ros.{name}")
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'ullt_ros' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
