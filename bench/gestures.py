"""The GESTURE figures of docs/GESTURES.md (the thesis's Figs. 4.7-4.15), from lockstep SITL flights.

Run:  .venv/bin/python bench/gestures.py [--out docs/gestures]      (or: make gestures)

Flies the shipped scenarios gesture_session (tilts, a dropped arm, two full turns) and gesture_loops
(three, two and one loop), and a short grip-and-lock script, all on the AR.Drone 2 with the default
parameters, and writes roll.png, pitch.png, yaw.png, lock.png, emg.png and loops.png to --out.
Prints what each flight measured (limits reached, loops counted, altitude lost, heading jump).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from companion.gesture import GestureParams  # noqa: E402
from missions import gesture_plots as plots  # noqa: E402
from missions.plots import save_figure  # noqa: E402
from missions.gesture_metrics import count_loops, heading_jumps  # noqa: E402
from missions.runner import run_scenario  # noqa: E402
from missions.scenario import load_scenario, scenario_from_dict  # noqa: E402

OUT = Path(__file__).resolve().parent.parent / "docs" / "gestures"
GRIP_AND_LOCK = """\
rest for 2
double_tap              # unlock
rest for 1
tilt forward 30 for 3
yaw 90 for 3            # the pilot turns away
grip for 1              # custom pose: the new neutral
rest for 1
off for 2               # the band taken off: locked
rest for 1
double_tap              # unlocked again
tilt back 30 for 3
silence 2               # out of range: locked after GST_TIMEOUT
rest for 2
"""


def _log(result):
    return next(iter(result.logs.values()))


def _quaternions(log):
    return np.stack([log[k] for k in ("q_w", "q_x", "q_y", "q_z")], axis=1)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT, help="directory for the figures (default docs/gestures)")
    args = parser.parse_args(argv)
    p = GestureParams()
    deg = math.degrees
    session = _log(run_scenario(load_scenario("gesture_session")))
    written = [save_figure(plots.angle_figure(session, "roll", deg(p.phi_max), deg(p.phi_lim)), args.out / "roll.png"),
               save_figure(plots.angle_figure(session, "pitch", deg(p.theta_max), deg(p.theta_lim)),
                          args.out / "pitch.png"),
               save_figure(plots.yaw_figure(session), args.out / "yaw.png")]
    print(f"session: reference pitch {session['tm_GST_THR'].min():.1f}..{session['tm_GST_THR'].max():.1f} deg, "
          f"roll {session['tm_GST_PHR'].min():.1f}..{session['tm_GST_PHR'].max():.1f} deg, "
          f"heading turned {session['tm_GST_PSR'].max():.0f} deg, largest heading step "
          f"{deg(heading_jumps(_quaternions(session))):.2f} deg")
    demo = scenario_from_dict({"name": "gesture_grip_lock", "duration": 26.0, "seed": 1, "vehicles": [{
        "airframe": "ardrone2", "position": [0.0, 0.0, 0.0], "mode": "GESTURE",
        "armband": {"script": GRIP_AND_LOCK, "start": 3.0}}]}, "gesture_grip_lock.toml")
    grip = _log(run_scenario(demo))
    written += [save_figure(plots.lock_figure(grip), args.out / "lock.png"),
                save_figure(plots.emg_figure(grip, p.emg_b), args.out / "emg.png")]
    loops = _log(run_scenario(load_scenario("gesture_loops")))
    written.append(save_figure(plots.loops_figure(loops, deg(p.b_theta)), args.out / "loops.png"))
    print(f"loops: {count_loops(_quaternions(loops))} counted from the attitude, "
          f"{loops['tm_GST_DONE'].max():.0f} flown by the mode")
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
