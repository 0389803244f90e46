"""Detectors for the faults no link timeout reveals: an IMU that stopped, a noisy IMU, a gyro that
disagrees with the motion capture, and a vehicle that does not follow its attitude set-point.

    detector = FaultDetector()
    found = detector.update(t, params, watched, accel, gyro, q_mocap, q, q_d, thrust, vz)
    # found: None, or (kind, text) once per kind and flight: "imu" (stuck, noisy, inconsistent),
    # "attitude" (attitude failure) or "thrust" (thrust loss)

- IMU stuck: accelerometer and gyro repeat their values bit for bit for FD_IMU_STALE_T (PX4's sensor
  validator calls a sensor stale after 100 equal samples) while the attitude estimate turned by more
  than FD_IMU_STALE_A: a noise-free simulator hovering in still air repeats its samples too.
- IMU noisy: the RMS change of the gyro between consecutive samples, averaged over FD_IMU_WIN, above
  FD_GYR_NOISE (a rigid body's rate does not jump by tenths of rad/s in 4 ms).
- IMU inconsistent: over each FD_IMU_WIN the gyro's integrated rotation and the motion capture's
  differ by more than FD_GYR_ERR times the window (needs an attitude that does not come from the
  gyro: motion capture, or the simulator's truth); a gyro bias shows here.
- Attitude failure: the estimated tilt more than FD_FAIL_ANG from the set-point's for FD_FAIL_TTRI
  without shrinking (PX4's failure detector FD_FAIL_R / FD_FAIL_P and FD_FAIL_R_TTRI, on the error
  to the set-point as ArduPilot's crash check has it, so that a flip that follows its set-point and
  a recovery from a tumble are not failures).
- Thrust loss: the thrust asked for at or above FD_TLOSS_THR of full thrust while the vehicle sinks
  faster than FD_TLOSS_VZ and does not slow down, for FD_TLOSS_T (ArduCopter's thrust-loss check:
  a motor or propeller gone, the others at their limit). A quad that loses a rotor cannot hold its height nor, often,
  its attitude: which of the two shows first depends on the airframe.

Pure: times and samples are given; nothing is read from a clock.
"""

from __future__ import annotations

import math

from companion.params import Param
from companion.quat import conj, mul, normalize

PARAMS = [
    Param("FD_IMU_STALE_T", 0.2, "s", "IMU stuck: accelerometer and gyro unchanged this long in flight", min=0.01),
    Param("FD_IMU_STALE_A", 1.0, "deg", "IMU stuck: only once the attitude estimate has turned more than this while "
          "the IMU stood still (a still hover repeats its samples)", min=0.0, max=90.0),
    Param("FD_GYR_NOISE", 0.3, "rad/s", "IMU noisy: RMS change between consecutive gyro samples above this "
          "(averaged over FD_IMU_WIN); 0 never", min=0.0),
    Param("FD_GYR_ERR", 0.3, "rad/s", "IMU inconsistent: the gyro's rotation differs from the motion capture's by "
          "more than this rate over FD_IMU_WIN; 0 never", min=0.0),
    Param("FD_IMU_WIN", 0.5, "s", "window of the IMU noise and consistency checks", min=0.05, max=10.0),
    Param("FD_IMU_ACT", 2, "", "IMU fault in flight: 0 none (warn only), 1 hold, 2 land, 3 return to launch "
          "(default land, as ArduPilot's EKF failsafe FS_EKF_ACTION 1)", min=0, max=3, integer=True),
    Param("FD_FAIL_ANG", 60.0, "deg", "attitude failure: tilt error to the set-point above this (PX4's FD_FAIL_R / _P); "
          "0 never", min=0.0, max=180.0),
    Param("FD_FAIL_TTRI", 0.3, "s", "attitude failure: the error lasts this long (PX4's FD_FAIL_R_TTRI)", min=0.02),
    Param("FD_TLOSS_THR", 0.9, "", "thrust loss: thrust asked for at or above this fraction of full thrust "
          "(ArduCopter's 90 %); 0 never", min=0.0, max=1.0),
    Param("FD_TLOSS_VZ", 0.5, "m/s", "thrust loss: while sinking faster than this", min=0.0),
    Param("FD_TLOSS_T", 0.5, "s", "thrust loss: for this long (ArduCopter: 1 s)", min=0.02),
    Param("FD_TLOSS_ACT", 2, "", "thrust loss in flight: 0 warn only (ArduCopter), 1 hold, 2 land (motors stop at "
          "the touchdown the landing detector sees), 3 return to launch", min=0, max=3, integer=True),
    Param("FD_ACT", 1, "", "attitude failure in flight: 0 warn only, 1 disarm (motors off: PX4's flight "
          "termination, ArduPilot's crash check)", min=0, max=1, integer=True),
]


_SLOWING = 0.2  # m/s: sinking this much slower than when it began is braking, not a thrust loss


def _body_z(q) -> tuple:
    """Body z in the inertial frame (q body -> inertial, scalar first, unit)."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _angle(q, r) -> float:
    """Angle of the rotation between two unit attitudes."""
    return 2.0 * math.acos(min(1.0, abs(q[0] * r[0] + q[1] * r[1] + q[2] * r[2] + q[3] * r[3])))


class FaultDetector:
    def __init__(self):
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new flight)."""
        self.reported: set[str] = set()  # kinds found this flight
        self._last_imu = None
        self._same_since: float | None = None
        self._q_same = None  # the attitude estimate when the IMU last changed
        self._sink_vz = 0.0  # the vertical speed when the sinking at full thrust began
        self._prev_gyro = None
        self._noise_sq = 0.0
        self._noise_n = 0
        self._noise_t0: float | None = None
        self._window_t0: float | None = None
        self._q_m0 = None  # the motion capture's attitude at the window's start
        self._q_g = (1.0, 0.0, 0.0, 0.0)  # the gyro's rotation since then
        self._gyro_t: float | None = None
        self._fail_since: float | None = None
        self._sink_since: float | None = None

    def update(self, t: float, params, watched: bool, accel, gyro, q_mocap, q, q_d,
               thrust: float | None = None, vz: float | None = None):
        """One IMU sample (and the attitudes of this tick); the newly found fault, once, or None.
        `watched`: flying in a mode the checks apply to (otherwise everything is forgotten)."""
        if not watched:
            if self.reported or self._window_t0 is not None:
                self.reset()
            return None
        found = None
        if accel is not None and gyro is not None:
            found = self._imu(t, params, accel, gyro, q_mocap, q)
        if found is None and q is not None and q_d is not None:
            found = self._attitude(t, params, q, q_d)
        if found is None and thrust is not None and vz is not None:
            found = self._thrust(t, params, thrust, vz)
        if found is not None:
            self.reported.add(found[0])
        return found

    # -- the IMU

    def _imu(self, t: float, params, accel, gyro, q_mocap, q):
        if "imu" in self.reported:
            return None
        sample = (accel, gyro)
        if sample != self._last_imu:
            self._last_imu, self._same_since, self._q_same = sample, t, q
        elif t - self._same_since >= params["FD_IMU_STALE_T"] - 1e-9 and q is not None \
                and self._q_same is not None and _angle(q, self._q_same) > math.radians(params["FD_IMU_STALE_A"]):
            return "imu", "IMU stuck"
        window = params["FD_IMU_WIN"]
        prev = self._prev_gyro
        if prev is not None:
            dx, dy, dz = gyro[0] - prev[0], gyro[1] - prev[1], gyro[2] - prev[2]
            self._noise_sq += dx * dx + dy * dy + dz * dz
            self._noise_n += 1
        self._prev_gyro = gyro
        if self._noise_t0 is None:
            self._noise_t0 = t
        elif t - self._noise_t0 >= window:
            rms = math.sqrt(self._noise_sq / max(self._noise_n, 1))
            self._noise_sq, self._noise_n, self._noise_t0 = 0.0, 0, t
            limit = params["FD_GYR_NOISE"]
            if limit > 0.0 and rms > limit:
                return "imu", f"IMU noisy: gyro {rms:.2f} rad/s"
        return self._consistency(t, params, gyro, q_mocap)

    def _consistency(self, t: float, params, gyro, q_mocap):
        """The gyro integrated between motion-capture attitudes, against their rotation."""
        if self._gyro_t is not None and self._q_m0 is not None:
            h = 0.5 * (t - self._gyro_t)  # q <- q + q (x) (0, w) dt / 2, normalised at the window's end
            x, y, z = gyro[0] * h, gyro[1] * h, gyro[2] * h
            a, b, c, d = self._q_g
            self._q_g = (a - b * x - c * y - d * z, b + a * x + c * z - d * y,
                         c + a * y - b * z + d * x, d + a * z + b * y - c * x)
        self._gyro_t = t
        if q_mocap is None:
            return None
        if self._q_m0 is None:
            self._q_m0, self._window_t0, self._q_g = q_mocap, t, (1.0, 0.0, 0.0, 0.0)
            return None
        span = t - self._window_t0
        if span < params["FD_IMU_WIN"]:
            return None
        moved = mul(conj(self._q_m0), q_mocap)
        w = abs(sum(a * b for a, b in zip(moved, normalize(self._q_g))))
        error = 2.0 * math.acos(min(1.0, w)) / span
        self._q_m0, self._window_t0, self._q_g = q_mocap, t, (1.0, 0.0, 0.0, 0.0)
        limit = params["FD_GYR_ERR"]
        if limit > 0.0 and error > limit:
            return "imu", f"IMU inconsistent: gyro off {error:.2f} rad/s"
        return None

    # -- the attitude

    def _attitude(self, t: float, params, q, q_d):
        """The tilt error (body z against the set-point's; yaw left out, as PX4's roll and pitch
        checks) above FD_FAIL_ANG for FD_FAIL_TTRI."""
        limit = math.radians(params["FD_FAIL_ANG"])
        if "attitude" in self.reported or limit <= 0.0:
            self._fail_since = None
            return None
        error = math.acos(max(-1.0, min(1.0, _dot(_body_z(q), _body_z(q_d)))))
        if error <= limit:
            self._fail_since = None
            return None
        if self._fail_since is None:
            self._fail_since = t
        if t - self._fail_since >= params["FD_FAIL_TTRI"] - 1e-9:
            return "attitude", f"Attitude failure: {math.degrees(error):.0f} deg off"
        return None

    # -- the thrust

    def _thrust(self, t: float, params, thrust: float, vz: float):
        """Full thrust asked for while sinking, and not slowing down (a vehicle braking a fall at full
        thrust slows; one that lost a rotor does not)."""
        limit = params["FD_TLOSS_THR"]
        if "thrust" in self.reported or limit <= 0.0 or thrust < limit or vz >= -params["FD_TLOSS_VZ"]:
            self._sink_since = None
            return None
        if self._sink_since is None or vz > self._sink_vz + _SLOWING:
            self._sink_since, self._sink_vz = t, vz  # (again) from here: it was slowing down
        if t - self._sink_since >= params["FD_TLOSS_T"] - 1e-9:
            return "thrust", f"Thrust loss: sinking {-vz:.1f} m/s at full thrust"
        return None
