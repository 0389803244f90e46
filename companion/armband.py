"""One sample of an EMG armband worn on the pilot's forearm (§4.1): the input stream "armband".

    ArmbandSample(t, q=None, gyro=None, accel=None, emg=(0,) * 8, pose=0)

Fields
    t       s, the armband program's clock: increasing within one stream (not the flight clock)
    q       forearm attitude (w, x, y, z), forearm frame -> world, in the thesis's convention
            (world z up; forearm x along the forearm toward the hand, y to the thumb side with the
            palm down, z out of the back of the hand). None when the band sends raw IMU only.
    gyro    rad/s, forearm frame (raw IMU; None when q is given and the IMU is not)
    accel   m/s^2, specific force in the forearm frame (about +g on z when held level, palm down)
    emg     the 8 EMG channels, signed 8-bit values (-128..127)
    pose    the band's pose code, Table 4.2: 0 rest, 1 fist, 2 wave in, 3 wave out,
            4 spread fingers, 5 double tap, 6 unknown (the band is not worn)

Tilting the hand down is a positive pitch (the vehicle pitches nose down and flies forward);
rolling the wrist clockwise seen from the elbow is a positive roll (the vehicle banks right).
"""

from __future__ import annotations

from dataclasses import dataclass

POSE_REST, POSE_FIST, POSE_WAVE_IN, POSE_WAVE_OUT, POSE_SPREAD, POSE_DOUBLE_TAP, POSE_UNKNOWN = range(7)
POSE_NAMES = ("rest", "fist", "wave in", "wave out", "spread fingers", "double tap", "unknown")
EMG_CHANNELS = 8
STREAM = "armband"


@dataclass(frozen=True, slots=True)
class ArmbandSample:
    t: float
    q: tuple | None = None
    gyro: tuple | None = None
    accel: tuple | None = None
    emg: tuple = (0,) * EMG_CHANNELS
    pose: int = POSE_REST
