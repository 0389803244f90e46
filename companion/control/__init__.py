"""Controllers by name; each meets the contract in companion/control/base.py.

Modules are imported when a controller is first asked for, so that listing names is cheap.
"""

from __future__ import annotations

import importlib

_REGISTRY = {
    "state_feedback": "companion.control.state_feedback:StateFeedback",
    "passivity": "companion.control.passivity:Passivity",
    "energy": "companion.control.energy:Energy",
    "energy_optimal": "companion.control.energy:EnergyOptimal",
    "bounded": "companion.control.bounded:Bounded",
    "sliding_mode": "companion.control.sliding_mode:SlidingMode",
    "euler_smc_backstepping": "companion.control.euler_baseline:EulerSmcBackstepping",
    "px4_cascade": "companion.control.px4_cascade:Px4Cascade",
    "geometric": "companion.control.geometric:Geometric",
    "formation_pd": "companion.control.formation_pd:FormationPd",  # the fleet's (4.28)-(4.29), §4.2
    "hopf_track": "companion.control.hopf_track:HopfTrack",  # the Hopf tracking law (5.9)-(5.10), §5.1
}

CONTROLLER_NAMES = tuple(_REGISTRY)
# The controllers built on the quaternion methods of the thesis (chapter 3).
QUATERNION_CONTROLLERS = ("state_feedback", "passivity", "energy", "energy_optimal", "bounded", "sliding_mode")


def controller_class(name: str):
    try:
        module_name, class_name = _REGISTRY[name].split(":")
    except KeyError:
        raise ValueError(f"unknown controller {name!r} (available: {', '.join(CONTROLLER_NAMES)})") from None
    return getattr(importlib.import_module(module_name), class_name)


def make_controller(name: str, model, params: dict | None = None):
    return controller_class(name)(model, params)


def vehicle_param_specs(controller: str) -> list:
    """Every parameter a vehicle flying `controller` accepts: the controller's and the estimator's."""
    from companion.estimator import ESTIMATOR_PARAMS
    return [*controller_class(controller).PARAMS, *ESTIMATOR_PARAMS]
