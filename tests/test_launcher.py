"""missions/launcher.py: CPU placement of the processes `quatstack up` starts (--cpus / Launch(cpus=...))."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from missions.launcher import Launch, LaunchError, parse_cpus

ROOT = Path(__file__).resolve().parents[1]
linux_only = pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="CPU affinity is Linux-only")


def allowed_list(pid: int) -> str:
    """The kernel's own view: /proc/PID/status Cpus_allowed_list."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("Cpus_allowed_list:"):
            return line.split(":", 1)[1].strip()
    raise AssertionError("no Cpus_allowed_list")


@linux_only
def test_launch_pins_the_simulator_and_every_companion(tmp_path):
    cpu = min(os.sched_getaffinity(0))
    before = os.sched_getaffinity(0)
    scenario = tmp_path / "two.toml"
    scenario.write_text('name = "two"\n[[vehicles]]\nposition = [0.0, 0.0, 0.0]\n'
                        '[[vehicles]]\nposition = [3.0, 0.0, 0.0]\n')
    launch = Launch(scenario, gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state", cpus=[cpu])
    with launch:
        assert len(launch.procs) == 4  # the simulator, the peer router and two companions
        for proc in launch.procs:
            assert proc.poll() is None
            assert os.sched_getaffinity(proc.pid) == {cpu}
            assert allowed_list(proc.pid) == str(cpu)
    assert os.sched_getaffinity(0) == before  # the launcher's own thread is put back


@linux_only
def test_cpus_none_pins_nothing(tmp_path):
    before = os.sched_getaffinity(0)
    launch = Launch("hover", gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state", cpus="none")
    with launch:
        for proc in launch.procs:
            assert os.sched_getaffinity(proc.pid) == before


@linux_only
def test_by_default_nothing_is_pinned_one_vehicle_or_a_fleet(tmp_path):
    before = os.sched_getaffinity(0)
    fleet = tmp_path / "two.toml"
    fleet.write_text('name = "two"\n[[vehicles]]\nposition = [0.0, 0.0, 0.0]\n'
                     '[[vehicles]]\nposition = [3.0, 0.0, 0.0]\n')
    for scenario in ("hover", fleet):
        launch = Launch(scenario, gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state")
        assert launch.cpus is None and launch.sim_cpus is None
        with launch:
            for proc in launch.procs:
                assert os.sched_getaffinity(proc.pid) == before


@linux_only
def test_sim_cpus_places_the_simulator_apart(tmp_path):
    usable = sorted(os.sched_getaffinity(0))
    if len(usable) < 2:
        pytest.skip("needs two CPUs")
    launch = Launch("hover", gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state",
                  cpus=[usable[1]], sim_cpus=[usable[0]])
    with launch:
        sim, companion = launch.procs
        assert os.sched_getaffinity(sim.pid) == {usable[0]}
        assert os.sched_getaffinity(companion.pid) == {usable[1]}


@linux_only
def test_cpu_lists_parse_and_bad_ones_are_one_line_errors():
    usable = os.sched_getaffinity(0)
    first = min(usable)
    assert parse_cpus(None) is None and parse_cpus("") is None
    assert parse_cpus(str(first)) == {first} == parse_cpus([first])
    if {0, 1} <= usable:
        assert parse_cpus("0,1") == {0, 1} == parse_cpus("0-1") == parse_cpus(" 1 , 0 ")
    beyond = max(usable) + 1
    for bad, words in (("x", "bad CPU list"), ("0,,1", "bad CPU list"), ("-1", "bad CPU list"),
                       ("3-1", "not a CPU number or range"), (str(beyond), f"CPU {beyond} is not available"),
                       ([beyond, first], f"CPU {beyond} is not available"), ([], "bad CPU list")):
        with pytest.raises(LaunchError, match=words) as err:
            parse_cpus(bad)
        assert "\n" not in str(err.value)
    with pytest.raises(LaunchError):  # Launch refuses it before starting anything
        Launch("hover", cpus=str(beyond))


@linux_only
def test_up_reports_a_bad_cpu_list_in_one_line():
    beyond = max(os.sched_getaffinity(0)) + 1
    for value in ("zero", str(beyond)):
        proc = subprocess.run([sys.executable, "-m", "missions.cli", "up", "hover", "--cpus", value, "--sim-port",
                               "0", "--gcs-port", "0", "--api-port", "0"], cwd=ROOT, capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 2
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("quatstack up: error: --cpus:"), proc.stderr
        assert proc.stdout == ""


# ------------------------------------------------------------------ `quatstack up` as a user runs it

UP = [sys.executable, "-m", "missions.cli", "up", "hover", "--gcs-port", "0", "--api-port", "0", "--sim-port", "0",
      "--armband-port", "0"]


def wait_for_text(path: Path, text: str, proc, seconds: float = 60.0) -> str:
    """The file's content once it holds `text` (polled; fails if `proc` ends first)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        content = path.read_text(errors="replace") if path.exists() else ""
        if text in content:
            return content
        assert proc.poll() is None, f"exited before {path.name} said {text!r}: {content[-500:]}"
        time.sleep(0.05)
    raise AssertionError(f"{path} never said {text!r}")


def children(pid: int) -> dict[int, str]:
    """pid -> command line of a process's children (Linux /proc)."""
    found = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            found[int(child)] = Path(f"/proc/{child}/cmdline").read_text().replace("\0", " ")
    return found


def started_up(state: Path, proc) -> None:
    """Wait until the simulator's clock runs and the companion has said hello in its log."""
    wait_for_text(state / "companion-sys1.log", "companion sys1: thesis_quad on the sitl bridge", proc)
    wait_for_text(state / "sitl.log", "clock started", proc)


@linux_only
def test_up_names_the_process_that_died_and_keeps_every_log(tmp_path):
    state = tmp_path / "state"
    up = subprocess.Popen([*UP, "--state-dir", str(state)], cwd=ROOT, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    try:
        started_up(state, up)
        (companion,) = [pid for pid, cmd in children(up.pid).items() if " companion " in cmd]
        os.kill(companion, signal.SIGKILL)
        out, err = up.communicate(timeout=60)
    finally:
        if up.poll() is None:
            up.kill()
    assert up.returncode == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"quatstack up: error: the companion of vehicle 1 (pid {companion}) exited with "
                               f"signal SIGKILL; log {state / 'companion-sys1.log'}: 'companion sys1: ")  # its last line
    assert lines[0].endswith("; everything else was stopped")
    assert "logs: " + str(state) in out
    sim_log = (state / "sitl.log").read_text()  # the simulator's log is kept, to its clean end
    assert "ready" in sim_log and "flight stack disconnected" in sim_log and "simulated " in sim_log


@linux_only
def test_up_in_a_scripts_background_stops_on_sigterm_with_every_child(tmp_path):
    """`quatstack up x &` in a script: the shell makes SIGINT ignored for it and its children, so
    they must be stopped with SIGTERM (before: SIGINT, ignored, then SIGKILL after 10 s)."""
    state, out = tmp_path / "state", tmp_path / "up.out"
    command = " ".join([*UP, "--state-dir", str(state)])
    script = subprocess.Popen(["sh", "-c", f'{command} > {out} 2>&1 & echo $!; wait $!; echo "exit $?"'],
                              cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        pid = int(script.stdout.readline())
        started_up(state, script)
        ignored = int(next(line.split()[1] for line in Path(f"/proc/{pid}/status").read_text().splitlines()
                           if line.startswith("SigIgn:")), 16)
        assert ignored & (1 << (signal.SIGINT - 1))  # as the shell left it, for up and its children
        os.kill(pid, signal.SIGTERM)
        rest, _ = script.communicate(timeout=60)
    finally:
        if script.poll() is None:
            script.kill()
    assert rest.strip() == "exit 0", out.read_text()
    # each child ended on the signal itself, cleanly, not on the SIGKILL that follows a stop timeout
    assert "companion sys1: stopped (SIGTERM)" in (state / "companion-sys1.log").read_text()
    assert "simulated " in (state / "sitl.log").read_text()


def test_up_gives_each_companion_its_scenarios_parameters(tmp_path):
    """A scenario's [vehicles.params] reach the companion process (its --param), as in `quatstack run`;
    a ground station reads them back over the PARAM protocol."""
    from missions.gcs_client import GcsClient
    scenario = tmp_path / "tuned.toml"
    scenario.write_text('name = "tuned"\n[[vehicles]]\nposition = [0.0, 0.0, 0.0]\ncontroller = "sliding_mode"\n'
                        '[vehicles.params]\nMIS_TAKEOFF_ALT = 3.5\nSM_RAMP = 0.3\n')
    launch = Launch(scenario, gcs_port=None, api_base=None, sim_base=0, state_root=tmp_path / "state")
    with launch:
        with GcsClient(f"udpin:127.0.0.1:{launch.gcs_port}", timeout=20.0) as gcs:
            assert gcs.param_get("MIS_TAKEOFF_ALT").value == pytest.approx(3.5)  # the flight logic's
            assert gcs.param_get("SM_RAMP").value == pytest.approx(0.3)  # a controller's


def test_companion_refuses_an_unknown_parameter_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "missions.cli", "companion", "--param", "NO_SUCH=1",
                           "--state-dir", str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [
        "quatstack companion: error: --param NO_SUCH: no such parameter (`quatstack params` lists them)"]
