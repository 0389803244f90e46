"""One vehicle's onboard pipeline: sensor samples in, motor commands out.

    onboard = Onboard(model, controller="state_feedback", estimator="auto", params={...})
    commands, output = onboard.step(t, reference, accel, gyro, mocap=None, truth=None)
    onboard.choose_estimator("gps")       # auto: the position source is known (companion/tick.py)

The same object runs in the in-process runner (missions/runner.py) and in the onboard
process behind a firmware bridge: it takes the time it is given (the simulator's in lockstep,
the monotonic clock in real time) and does no I/O.  `reference` is a callable
`(t, state) -> Reference | None` (a trajectory's `sample`, or the mode manager); None means
"motors off" (disarmed, or landed and idle), answered with zero commands.

Loops: one pass per sensor frame; the attitude loop (reference, controller, mixer: LOOP_ATT_HZ,
250 Hz) runs when due on the given time. The mode manager's position loop (LOOP_POS_HZ) lives in
companion/mode_manager.py.

Parameters: one flat table for the vehicle — every controller's, the estimator's, the loops' — so that
the MAVLink PARAM protocol can show and set all of them, and CTL_TYPE switches controllers
(on the ground) without losing anyone's settings.
"""

from __future__ import annotations

from companion.control import CONTROLLER_NAMES, controller_class
from companion.control.base import ControlOutput, Reference, VehicleModel, VehicleState
from companion.estimator import ESTIMATOR_PARAMS, ESTIMATORS
from companion.loops import ATTITUDE_LOOP_PARAM, RateGate
from companion.mixer import Mixer
from companion.params import Param, ParamError, ParamSet

AUTO = "auto"  # the estimator chosen from the sensors that arrive (choose_estimator)
AUTO_CHOICES = {"mocap": "mocap", "gps": "ins"}  # position source (companion/position_source.py) -> estimator
ESTIMATOR_NAMES = (*ESTIMATORS, AUTO)  # EST_TYPE numbers: new names go last, stored values keep their meaning
AUTO_WAIT_PARAM = Param("EST_AUTO_WAIT", 1.0, "s", "estimator auto (and the auto origin): how long good GPS "
                        "fixes must arrive without motion capture before the vehicle counts as flying on GPS",
                        min=0.0, max=60.0)


def vehicle_params() -> list[Param]:
    """Every parameter the onboard pipeline exposes, each name once."""
    specs: dict[str, Param] = {}
    for name in CONTROLLER_NAMES:
        for p in controller_class(name).PARAMS:
            specs.setdefault(p.name, p)
    for p in ESTIMATOR_PARAMS + [ATTITUDE_LOOP_PARAM, AUTO_WAIT_PARAM]:
        specs.setdefault(p.name, p)
    specs["CTL_TYPE"] = Param("CTL_TYPE", 0, "", "controller: " + ", ".join(
        f"{i} {n}" for i, n in enumerate(CONTROLLER_NAMES)), min=0, max=len(CONTROLLER_NAMES) - 1, integer=True)
    specs["EST_TYPE"] = Param("EST_TYPE", ESTIMATOR_NAMES.index(AUTO), "", "estimator: " + ", ".join(
        f"{i} {n}" for i, n in enumerate(ESTIMATOR_NAMES)) + " (motion capture -> mocap, GPS + IMU -> ins; "
        "ins until the sensors tell)", min=0, max=len(ESTIMATOR_NAMES) - 1, integer=True)
    return list(specs.values())


class Onboard:
    def __init__(self, model: VehicleModel, controller: str = "state_feedback", estimator: str = AUTO,
                 params: dict | None = None):
        self.model = model
        self.auto_choice: str | None = None  # what `auto` chose (choose_estimator), None before
        self.mixer = Mixer(model)
        self.params = ParamSet(vehicle_params())
        self.params.set("CTL_TYPE", CONTROLLER_NAMES.index(controller))
        self.params.set("EST_TYPE", ESTIMATOR_NAMES.index(estimator))
        if params:
            self.params.update(params)
        self._build()
        self.last_output: ControlOutput | None = None
        self.last_state: VehicleState | None = None
        self.attitude_gate = RateGate(self.params["LOOP_ATT_HZ"])
        self._commands: list[float] | None = None
        self._ref: Reference | None = None  # what the attitude loop flew last

    @property
    def last_reference(self) -> Reference | None:
        """The reference the attitude loop flew last."""
        return self._ref

    @property
    def controller_name(self) -> str:
        return CONTROLLER_NAMES[int(self.params["CTL_TYPE"])]

    @property
    def estimator_name(self) -> str:
        """EST_TYPE's name (possibly "auto")."""
        return ESTIMATOR_NAMES[int(self.params["EST_TYPE"])]

    @property
    def estimator_in_use(self) -> str:
        """The estimator that runs: EST_TYPE's, or what `auto` chose (ins until it chooses)."""
        name = self.estimator_name
        return (self.auto_choice or "ins") if name == AUTO else name

    def choose_estimator(self, source: str) -> str | None:
        """The position source is known (companion/position_source.py): `auto` settles on its estimator.
        Returns the estimator now chosen when EST_TYPE is auto, else None."""
        self.auto_choice = AUTO_CHOICES[source]
        if self.estimator_name != AUTO:
            return None
        if type(self.estimator) is not ESTIMATORS[self.auto_choice]:
            self._build_estimator()
        return self.auto_choice

    def _own(self, specs) -> dict:
        names = {p.name for p in specs}
        return {k: v for k, v in self.params.values.items() if k in names}

    def _build(self) -> None:
        self._build_controller()
        self._build_estimator()

    def _build_controller(self) -> None:
        cls = controller_class(self.controller_name)
        self.controller = cls(self.model, self._own(cls.PARAMS))

    def _build_estimator(self) -> None:
        self.estimator = ESTIMATORS[self.estimator_in_use](self._own(ESTIMATOR_PARAMS))

    def set_param(self, name: str, value) -> None:
        """Set one parameter; the controller re-reads its gains, CTL_TYPE/EST_TYPE rebuild."""
        old = dict(self.params.values)
        self.params.set(name, value)
        try:
            if name == "CTL_TYPE":  # a new controller; the estimate carries on
                self._build_controller()
            elif name == "EST_TYPE":
                self._build_estimator()
            elif name == "LOOP_ATT_HZ":
                self.attitude_gate.set_rate(self.params[name])
            elif name in self.controller.params.specs:
                self.controller.params.set(name, self.params[name])
                self.controller.reload()
            elif name in getattr(self.estimator, "params", ParamSet([])).specs:
                self.estimator.params.set(name, self.params[name])
        except ParamError:
            self.params.values = old  # e.g. a bound pair the controller refuses: keep the old table
            self._build_controller()
            raise

    def step(self, t: float, reference, accel, gyro, mocap=None, truth=None, gps=None, baro=None, mag=None,
             law=None, hold: bool = False):
        """One pass per sensor frame: the estimator takes every sample; `reference`, the controller and
        the mixer run when the attitude loop is due (LOOP_ATT_HZ), the last commands hold in between
        and on a frame with `hold` (a stale frame, newer ones already queued: only its samples count).
        mocap/truth: (p, v, q) or None; with neither, the last pose holds. gps: (p, v, eph, epv) in
        the local thesis frame (m, m/s), baro: altitude above the origin (m), mag: body field
        (gauss), each only when a new sample arrived with this tick. law: None, or
        `law(t, state, ref, dt, controller) -> AttitudeOverride | None`, a flight mode's own attitude
        law and motor gate for this tick (companion/modes/base.py; Vehicle.attitude_law)."""
        est = self.estimator
        est.on_imu(t, accel, gyro)
        if mag is not None:
            est.on_mag(t, mag)
        if gps is not None:
            est.on_gps(t, *gps)
        if baro is not None:
            est.on_baro(t, baro)
        pose = mocap if mocap is not None else truth
        if pose is not None:
            est.on_mocap(t, *pose)
        if (hold or not self.attitude_gate.due(t)) and self._commands is not None:
            return self._commands, self.last_output, self._ref  # between attitude ticks: hold
        state = est.estimate()
        self.last_state = state
        ref = reference(t, state)
        if ref is None:
            commands = [0.0] * len(self.model.rotors)
            out = None
        else:
            dt = self._dt(t)
            own = law(t, state, ref, dt, self.controller) if law is not None else None
            if own is None:
                out = self.controller.update(state, ref, dt)
                commands = self.mixer.mix(out.thrust, out.torque)
            else:  # rotor speed x gate: thrust x gate^2 ((4.56))
                out = own.output
                gate2 = own.gate * own.gate
                thrusts = self.mixer.rotor_thrusts(out.thrust, out.torque)
                commands = [self.mixer.command_from_thrust(f * gate2) for f in thrusts]
        self.last_output, self._commands, self._ref = out, commands, ref
        return commands, out, ref

    _t_prev: float | None = None

    def _dt(self, t: float) -> float:
        prev, self._t_prev = self._t_prev, t
        return 0.0 if prev is None or t < prev else t - prev  # a clock that went back: no step
