"""Fleet planners by name (FRM_PLANNER picks one); each meets companion/planners/base.py.

Modules are imported when a planner is first asked for, so that listing names is cheap.
"""

from __future__ import annotations

import importlib

_REGISTRY = {
    "pso": "companion.planners.pso_planner:PsoPlanner",  # the thesis's (§4.2)
    "apf": "companion.planners.apf:ApfPlanner",  # baseline: artificial potential fields
    "mpc": "companion.planners.mpc:MpcPlanner",  # baseline: a small linear MPC (OSQP)
}

PLANNER_NAMES = tuple(_REGISTRY)


def planner_class(name: str):
    try:
        module_name, class_name = _REGISTRY[name].split(":")
    except KeyError:
        raise ValueError(f"unknown planner {name!r} (available: {', '.join(PLANNER_NAMES)})") from None
    return getattr(importlib.import_module(module_name), class_name)


def make_planner(name: str, params):
    return planner_class(name)(params)
