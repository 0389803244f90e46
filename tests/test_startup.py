"""Every process a user starts (quatstack up starts several, a test suite hundreds) loads only what
its start needs: the heavy libraries are imported where they are first used (filterpy's scipy.stats
by the first target report, osqp by the first MPC planner, matplotlib by the first plot, mavsdk by
`--client mavsdk`, jsbsim by a JSBSim vehicle, dask by `--engine dask`).  The onboard process loads
the flight ones (companion/process.py FLIGHT_LIBRARIES) at its start, never first in the air: a
second's import there stalled the loop past FS_FC_TIMEOUT and landed an ORBIT_PAIR pair."""

import subprocess
import sys

HEAVY = ("scipy", "matplotlib", "mavsdk", "filterpy", "osqp", "jsbsim", "dask", "distributed", "rotorpy")
ENTRY_POINTS = ("missions.cli", "missions.companion_cli", "missions.gcs_cli", "missions.launcher", "sitl.cli",
                "companion.process", "missions.runner")


def test_the_command_line_and_the_processes_start_without_the_heavy_libraries():
    probe = (f"import sys\nimport {', '.join(ENTRY_POINTS)}\n"
             f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True).stdout
    assert out.strip() == "[]", out


def test_the_first_target_report_loads_filterpy():
    probe = ("import sys\nfrom companion.contacts import Contacts\n"
             "from companion.target_estimate import TargetTracker, PARAMS\nfrom companion.params import ParamSet\n"
             "tracker, contacts = TargetTracker(ParamSet(PARAMS)), Contacts()\n"
             "before = ['filterpy' in sys.modules]\n"
             "contacts.heard(0.0, 201, kind=10, p=(1.0, 2.0, 0.0))\n"  # a ground rover's first report
             "estimate = tracker.update(0.1, contacts)\n"
             "print(before + ['filterpy' in sys.modules], round(estimate.p[0], 3))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "[False, True] 1.0", out.stdout + out.stderr


def test_the_onboard_process_has_its_flight_libraries_before_it_flies():
    probe = ("import asyncio, sys\nfrom companion.process import _load_flight_libraries, FLIGHT_LIBRARIES\n"
             "asyncio.run(asyncio.to_thread(_load_flight_libraries))\n"
             "print(all(name in sys.modules for name in FLIGHT_LIBRARIES))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "True", out.stdout + out.stderr
