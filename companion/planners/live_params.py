"""A planner's parameter values, read each tick from a live source (the vehicle's ParamSet, which
PARAM_SET may change between ticks) and checked again only when one of them changed.

    live = LiveParams(PARAMS, params)      # a bad value raises ParamError now
    values = live.current()                # a ParamSet of PARAMS; the same object until a value changes
"""

from __future__ import annotations

from companion.params import Param, ParamSet
from companion.planners.fleet_cost import own_param_set


class LiveParams:
    def __init__(self, specs: list[Param], params):
        self.specs, self.params = specs, params
        self._names = [p.name for p in specs]
        self._snapshot: tuple | None = None
        self._values = self.current()

    def _source(self) -> dict:
        return self.params.values if isinstance(self.params, ParamSet) else dict(self.params or {})

    def current(self) -> ParamSet:
        source = self._source()
        snapshot = tuple(source.get(name) for name in self._names)
        if snapshot != self._snapshot:
            self._values = own_param_set(self.specs, self.params)
            self._snapshot = snapshot
        return self._values
