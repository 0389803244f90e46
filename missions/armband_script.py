"""Synthetic armband streams from a script of gestures, for tests and demos.

    synthetic_samples(script, rate=50.0, seed=0) -> list[ArmbandSample]

The same script, rate and seed always give the same samples (t from 0 at 1/rate, q filled,
pose and the 8 EMG channels; no raw IMU: `raw_imu` derives gyro and accelerometer from q).
A script is a text of steps separated by ';' or new lines, '#' starting a comment; each step is
`NAME [ARGS] [for SECONDS]` (defaults in brackets):

    rest [for 1]                       arm at the neutral pose (tremor), pose 0, EMG low
    tilt left|right|forward|back DEG [for 2]
                                       eased into the tilt (0.3 s), held, eased back (0.3 s);
                                       forward = hand down = +pitch, right = +roll
    yaw DEG [for 4]                    the pilot turns on the spot by DEG at a constant rate
                                       (+ counter-clockwise seen from above; may exceed 360)
    drop [for 2]                       the arm drops to hang down (pitch 80 deg), held, raised
    double_tap [for 0.3]               pose 5 for the first 0.3 s, rest after
    up_down_up | down_up_down | up | down
                                       the forearm pitched by 35 deg in that order, each
                                       excursion 0.5 s, 0.2 s at neutral between; up = hand
                                       raised = negative pitch
    grip [for 1]                       firm grip: all 8 EMG channels at |EMG| 60..100, pose 0
    off [for 2]                        band taken off: pose 6, EMG about 0, lying still on a
                                       table (on its side: roll 30 deg, no tremor)
    silence SECONDS                    no samples at all (out of range); the clock advances
    noise on|off                       tremor on (default) or off
    at SECONDS                         rest until that absolute time (the clock must not be past it)

Attitude: q = q_z(heading + tremor) (x) q_y(pitch + tremor) (x) q_x(roll + tremor) (the
quaternion of companion/quat.py's from_euler_zyx), forearm frame -> world, heading 0 at the
start and kept between steps (a yaw step changes it for good).  Tremor: a first-order random
process per axis (0.4 deg standard deviation, 0.3 s correlation time).  EMG at rest: each channel
uniform in -8..8.

`scripts` holds the named demo scripts; missions/armband/NAME.jsonl are recordings of them made
by `python -m missions.armband_script` (tests/test_armband.py checks they are up to date).
"""

from __future__ import annotations

import math
import random
import sys
from pathlib import Path

from companion.armband import (
    EMG_CHANNELS, POSE_DOUBLE_TAP, POSE_REST, POSE_UNKNOWN, ArmbandSample, save_samples,
)
from companion.quat import conj, from_euler_zyx, mul, rotate_inv, rotation_vector, shortest

TREMOR_STD = math.radians(0.4)  # rad, per axis
TREMOR_TAU = 0.3  # s, correlation time of the tremor
EASE = 0.3  # s, into and out of a tilt or a drop
DROP_PITCH = 80.0  # deg, the arm hanging down
SEQ_PITCH = 35.0  # deg, one excursion of an up/down sequence
SEQ_EXCURSION = 0.5  # s, one excursion (eased in, held, eased back)
SEQ_GAP = 0.2  # s, at neutral between two excursions
SEQ_EASE = 0.15  # s, into and out of one excursion
TAP_POSE_TIME = 0.3  # s the band reports pose 5
EMG_REST = 8  # |EMG| at most, each channel, at rest
EMG_GRIP = (60, 100)  # |EMG| range, each channel, in a firm grip
OFF_ROLL = 30.0  # deg, a band lying on its side on the table
G = 9.81  # m/s^2

RECORDINGS = Path(__file__).resolve().parent / "armband"

scripts: dict[str, str] = {
    "session": """\
# The thesis's first test (Fig. 4.7-4.14): unlock, tilt both ways on both axes, drop the arm,
# two full turns on the spot.
rest for 2
double_tap              # unlock
rest for 2
tilt right 30 for 3
rest for 1
tilt left 30 for 3
rest for 1
tilt forward 40 for 3   # past the 15 deg saturation of the reference
rest for 1
tilt back 40 for 3
rest for 1
drop for 3              # beyond the cut-off: a level reference
rest for 2
yaw 720 for 16          # two full turns, counter-clockwise
rest for 2
""",
    "loops": """\
# The thesis's second test (Fig. 4.15): unlock, then a triple, a double and a single loop,
# hovering in between (Table 4.1).
rest for 2
double_tap              # unlock
rest for 3
double_tap              # sequence: down, up, down = three loops
down_up_down
rest for 10
double_tap              # sequence: up, down, up = two loops
up_down_up
rest for 8
double_tap              # no gesture = one loop
rest for 8
""",
}

_DIRECTIONS = {"left": (-1.0, 0.0), "right": (1.0, 0.0), "forward": (0.0, 1.0), "back": (0.0, -1.0)}
_SEQUENCES = {"up_down_up": (-1, 1, -1), "down_up_down": (1, -1, 1), "up": (-1,), "down": (1,)}
_DEFAULT_FOR = {"rest": 1.0, "tilt": 2.0, "yaw": 4.0, "drop": 2.0, "double_tap": TAP_POSE_TIME,
                "grip": 1.0, "off": 2.0}
STEPS = ("rest", "tilt", "yaw", "drop", "double_tap", *_SEQUENCES, "grip", "off", "silence", "noise", "at")


def _ease(s: float) -> float:
    """0 -> 1 smoothly (zero slope at both ends) for s in [0, 1]."""
    s = min(1.0, max(0.0, s))
    return 0.5 - 0.5 * math.cos(math.pi * s)


def _profile(t: float, duration: float, ease: float) -> float:
    """0 -> 1 over `ease`, held, 1 -> 0 over the last `ease` of `duration` (shorter ramps if it is short)."""
    ease = min(ease, 0.5 * duration)
    if ease <= 0.0:
        return 1.0
    return min(_ease(t / ease), _ease((duration - t) / ease))


class _Generator:
    def __init__(self, rate: float, seed: int):
        self.rate, self.dt = rate, 1.0 / rate
        self.rng = random.Random(seed)
        self.k = 0  # index of the next sample: t = k / rate
        self.heading = 0.0  # rad
        self.noise = True
        self.tremor = [0.0, 0.0, 0.0]
        self.samples: list[ArmbandSample] = []

    def count(self, seconds: float) -> int:
        return max(0, round(seconds * self.rate))

    def _tremor(self) -> tuple:
        if not self.noise:
            self.tremor = [0.0, 0.0, 0.0]
            return (0.0, 0.0, 0.0)
        a = math.exp(-self.dt / TREMOR_TAU)
        b = TREMOR_STD * math.sqrt(1.0 - a * a)
        self.tremor = [a * x + b * self.rng.gauss(0.0, 1.0) for x in self.tremor]
        return tuple(self.tremor)

    def _emg(self, low: int, high: int) -> tuple:
        return tuple(self.rng.choice((-1, 1)) * self.rng.randint(low, high) for _ in range(EMG_CHANNELS))

    def emit(self, roll: float = 0.0, pitch: float = 0.0, heading: float | None = None,
             pose: int = POSE_REST, emg: tuple | None = None, tremor: bool = True) -> None:
        """One sample of the arm at (roll, pitch) rad, heading (rad, default the pilot's)."""
        tr, tp, ty = self._tremor() if tremor else (0.0, 0.0, 0.0)
        yaw = self.heading if heading is None else heading
        q = tuple(round(c, 9) for c in from_euler_zyx(roll + tr, pitch + tp, yaw + ty))
        if emg is None:
            emg = tuple(self.rng.randint(-EMG_REST, EMG_REST) for _ in range(EMG_CHANNELS))
        self.samples.append(ArmbandSample(t=round(self.k * self.dt, 9), q=q, emg=emg, pose=pose))
        self.k += 1

    # --------------------------------------------------------------- the steps
    def rest(self, duration: float) -> None:
        for _ in range(self.count(duration)):
            self.emit()

    def tilt(self, roll_deg: float, pitch_deg: float, duration: float, ease: float = EASE) -> None:
        n = self.count(duration)
        for i in range(n):
            s = _profile(i * self.dt, n * self.dt, ease)
            self.emit(math.radians(roll_deg) * s, math.radians(pitch_deg) * s)

    def yaw(self, deg: float, duration: float) -> None:
        n = self.count(duration)
        start = self.heading
        for i in range(n):
            self.emit(heading=start + math.radians(deg) * (i + 1) / n)
        self.heading = start + math.radians(deg)

    def double_tap(self, duration: float) -> None:
        taps = self.count(min(duration, TAP_POSE_TIME))
        for i in range(self.count(duration)):
            self.emit(pose=POSE_DOUBLE_TAP if i < taps else POSE_REST)

    def sequence(self, signs: tuple) -> None:
        for j, sign in enumerate(signs):
            if j:
                self.rest(SEQ_GAP)
            self.tilt(0.0, sign * SEQ_PITCH, SEQ_EXCURSION, SEQ_EASE)

    def grip(self, duration: float) -> None:
        for _ in range(self.count(duration)):
            self.emit(emg=self._emg(*EMG_GRIP))

    def off(self, duration: float) -> None:
        self.tremor = [0.0, 0.0, 0.0]
        for _ in range(self.count(duration)):
            self.emit(roll=math.radians(OFF_ROLL), pose=POSE_UNKNOWN, emg=self._emg(0, 1), tremor=False)


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{what}: {text!r} is not a finite number")
    return value


def _run_step(gen: _Generator, words: list[str], where: str) -> None:
    name, args = words[0], words[1:]
    if name not in STEPS:
        raise ValueError(f"{where}: unknown step {name!r} (steps: {', '.join(STEPS)})")
    duration = None
    if len(args) >= 2 and args[-2] == "for":
        if name not in _DEFAULT_FOR:
            raise ValueError(f"{where}: {name} takes no 'for SECONDS'")
        duration = _number(args[-1], f"{where}: {name} for")
        if duration <= 0.0:
            raise ValueError(f"{where}: {name} for {args[-1]}: the duration must be > 0 s")
        args = args[:-2]
    elif name in _DEFAULT_FOR:
        duration = _DEFAULT_FOR[name]
    usage = {"tilt": "tilt left|right|forward|back DEG [for SECONDS]", "yaw": "yaw DEG [for SECONDS]",
             "silence": "silence SECONDS", "noise": "noise on|off", "at": "at SECONDS"}
    wanted = 2 if name == "tilt" else (1 if name in usage else 0)
    if len(args) != wanted:
        raise ValueError(f"{where}: {' '.join(words)!r}: expected {usage.get(name, name + ' [for SECONDS]')}")
    if name == "rest":
        gen.rest(duration)
    elif name == "tilt":
        if args[0] not in _DIRECTIONS:
            raise ValueError(f"{where}: tilt {args[0]!r}: the direction is left, right, forward or back")
        deg = _number(args[1], f"{where}: tilt {args[0]}")
        if not 0.0 <= deg <= 90.0:
            raise ValueError(f"{where}: tilt {args[0]} {args[1]}: the angle is 0..90 deg")
        roll, pitch = _DIRECTIONS[args[0]]
        gen.tilt(roll * deg, pitch * deg, duration)
    elif name == "yaw":
        gen.yaw(_number(args[0], f"{where}: yaw"), duration)
    elif name == "drop":
        gen.tilt(0.0, DROP_PITCH, duration)
    elif name == "double_tap":
        gen.double_tap(duration)
    elif name in _SEQUENCES:
        gen.sequence(_SEQUENCES[name])
    elif name == "grip":
        gen.grip(duration)
    elif name == "off":
        gen.off(duration)
    elif name == "silence":
        seconds = _number(args[0], f"{where}: silence")
        if seconds < 0.0:
            raise ValueError(f"{where}: silence {args[0]}: the time must be >= 0 s")
        gen.k += gen.count(seconds)
    elif name == "noise":
        if args[0] not in ("on", "off"):
            raise ValueError(f"{where}: noise {args[0]!r}: expected on or off")
        gen.noise = args[0] == "on"
    elif name == "at":
        seconds = _number(args[0], f"{where}: at")
        if seconds < 0.0:
            raise ValueError(f"{where}: at {args[0]}: the time must be >= 0 s")
        k = gen.count(seconds)
        if k < gen.k:
            raise ValueError(f"{where}: at {args[0]}: the script is already at {gen.k * gen.dt:g} s")
        for _ in range(k - gen.k):
            gen.emit()


def synthetic_samples(script: str, rate: float = 50.0, seed: int = 0) -> list[ArmbandSample]:
    """The samples of `script` (see the module docstring); ValueError naming the line for bad input."""
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and 0.0 < rate <= 1000.0):
        raise ValueError(f"rate {rate!r}: expected 0 < rate <= 1000 Hz")
    gen = _Generator(float(rate), int(seed))
    for number, line in enumerate(script.splitlines(), 1):
        for step in line.split("#", 1)[0].split(";"):
            words = step.split()
            if words:
                _run_step(gen, words, f"line {number}")
    return gen.samples


def raw_imu(samples: list[ArmbandSample], keep_q: bool = False) -> list[ArmbandSample]:
    """The same samples as a band sending raw IMU: gyro (rad/s, forearm frame) the rate at each
    sample (central difference of q over its neighbours; one-sided at the ends of the stream and
    of a silence), accel = gravity's specific force in the forearm frame (the arm's own
    acceleration neglected); q dropped unless keep_q."""
    out = []
    for i, s in enumerate(samples):
        before = samples[i - 1] if i > 0 and 0.0 < s.t - samples[i - 1].t <= 0.1 else s
        after = samples[i + 1] if i + 1 < len(samples) and 0.0 < samples[i + 1].t - s.t <= 0.1 else s
        dt = after.t - before.t
        gyro = _body_rate(before.q, after.q, dt) if dt > 0.0 else (0.0, 0.0, 0.0)
        accel = rotate_inv(s.q, (0.0, 0.0, G))
        out.append(ArmbandSample(t=s.t, q=s.q if keep_q else None, gyro=gyro, accel=accel,
                                 emg=s.emg, pose=s.pose))
    return out


def _body_rate(q0: tuple, q1: tuple, dt: float) -> tuple:
    """The constant body rate taking q0 to q1 in dt: 2 ln(q0* (x) q1) / dt (rad/s, body frame)."""
    rv = rotation_vector(shortest(mul(conj(q0), q1)))
    return (rv[0] / dt, rv[1] / dt, rv[2] / dt)


def write_recordings(directory: Path = RECORDINGS) -> list[Path]:
    """missions/armband/NAME.jsonl for each named script, at 50 Hz, seed 0."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, script in scripts.items():
        path = directory / f"{name}.jsonl"
        save_samples(path, synthetic_samples(script))
        written.append(path)
    return written


if __name__ == "__main__":  # python -m missions.armband_script: regenerate the shipped recordings
    for written_path in write_recordings(Path(sys.argv[1]) if len(sys.argv) > 1 else RECORDINGS):
        print(written_path)
