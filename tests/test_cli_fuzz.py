"""Random bad arguments for every `quatstack` subcommand: each is refused with exit status 2,
one line on stderr, and no traceback, before anything starts (no process, no socket).

Each case is a cheap, otherwise valid command line of one subcommand with one to three
"poisons" drawn from what that subcommand must refuse: an unknown option, a value outside an
option's domain (not a number, NaN, infinite, out of range), a name or file that does not
exist, a malformed connection string, a spare positional.  The CLI's `main` runs in-process
(argparse and the checks before any work are the same code as in a process); the last test
runs a few cases as real processes, where a traceback would really print.  The draws are
derandomized (the same cases every run, so a failure is reproducible); raise max_examples
locally to explore further.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from missions.cli import main

ROOT = Path(__file__).resolve().parents[1]
MISSING = "no/such/file.plan"
NOT_NUMBERS = ["abc", "", "1,5", "0x", "--", "nan", "NaN", "inf", "-inf", "1e999", "é"]
NOT_POSITIVE = ["0", "-1", "-0.5", "-1e9"]
BAD_PORTS = ["-1", "65536", "99999", "abc", "1.5"]
BAD_SYSIDS = ["0", "256", "-1", "abc", "1.5"]
BAD_CONNECTIONS = ["nonsense", "udpin:", "udpin:14550", "tcp:host", "udpout:127.0.0.1:99999", "udp::",
                   "serial:", "tcp:127.0.0.1:-4"]
junk_words = st.text(st.characters(min_codepoint=0x21, max_codepoint=0x7e), min_size=1, max_size=12)


def option(name, values):
    return st.sampled_from(values).map(lambda v: [name, v])


def positional_after(base, values):
    return st.sampled_from(values).map(lambda v: [*base, v])


def unknown_option():
    return junk_words.map(lambda w: [f"--zz{w}"])


def spare_positional():
    return junk_words.filter(lambda w: not w.startswith("-")).map(lambda w: [f"spare_{w}"])


number = NOT_NUMBERS + NOT_POSITIVE

# subcommand -> (a cheap base command line, the poisons it must refuse[, what follows them]);
# "gcs" options go before a subcommand, and positional poisons are drawn one at a time (two of
# them could make a valid command line)
CASES = {
    "run": (["run", "hover", "--quiet"], [
        option("--duration", number), option("--param", ["X", "=1", "SF_KPT_X", "SF_KPT_X=abc", "NO_SUCH=1"]),
        option("--controller", ["no_such_controller", ""]), option("--trial", ["abc", "-1", "1.5", "9" * 20, "5"]),
        unknown_option()]),
    "campaign": (["campaign", "tumble_campaign", "--trials", "1", "--quiet"], [
        option("--trials", NOT_NUMBERS + NOT_POSITIVE + ["1.5"]), option("--seed", ["abc", "-1", "1.5", "9" * 20]),
        option("--workers", ["0", "-2", "abc"]), option("--engine", ["ray", ""]), option("--scheduler", ["tcp://x:1"]),
        option("--controller", ["no_such"]), option("--param", ["NO_SUCH=1", "X"]), unknown_option()]),
    "campaign file": (["campaign", MISSING], [st.just([])]),
    "run file": (["run", MISSING], [st.just([])]),
    "scenarios": (["scenarios"], [unknown_option(), spare_positional()]),
    "airframes": (["airframes"], [unknown_option(), spare_positional()]),
    "params": (["params"], [option("--controller", ["no_such", "x"]), unknown_option(), spare_positional()]),
    "up": (["up", "hover", "--gcs-port", "0", "--api-port", "0", "--sim-port", "0"], [
        option("--speed", number), option("--gcs-port", BAD_PORTS[3:]), option("--cpus", ["x", "-1", "3-1", "0,,1"]),
        option("--armband-port", BAD_PORTS[3:]), unknown_option()]),
    "up file": (["up", MISSING], [st.just([])]),
    "demo": (["demo", "--plan", MISSING], [st.just([]), unknown_option()]),
    "sitl": (["sitl", "hover", "--base-port", "0"], [
        option("--base-port", BAD_PORTS), option("--speed", number), option("--duration", number),
        option("--sensor-rate", number), option("--wait", ["some", ""]), unknown_option()]),
    "sitl file": (["sitl", MISSING], [st.just([])]),
    "companion": (["companion", "--fc", "tcp:127.0.0.1:4560"], [
        option("--sysid", BAD_SYSIDS), option("--airframe", ["no_such_frame", MISSING]),
        option("--bridge", ["px5", ""]), option("--controller", ["no_such"]), option("--estimator", ["gps"]),
        option("--duration", number), st.sampled_from([["--origin", "nan", "0", "0"], ["--origin", "91", "0", "0"],
                                                       ["--origin", "0", "181", "0"], ["--origin", "0", "0", "inf"],
                                                       ["--origin", "1", "2"]]),
        option("--fc", BAD_CONNECTIONS), option("--armband", BAD_CONNECTIONS + ["tcp:127.0.0.1:5", "udpout:1.2.3.4:5"]),
        unknown_option()]),
    "armband": (["armband", "--synthetic", "rest", "--to", "udp:127.0.0.1:9", "--quiet"], [
        option("--speed", number), option("--rate", number + ["1001"]), option("--seed", ["abc", "-1", "1.5", "9" * 20]),
        option("--to", BAD_CONNECTIONS + ["udpin:127.0.0.1:5", "udp:127.0.0.1:0", "tcp:127.0.0.1:5"]),
        option("--synthetic", ["jump", "tilt sideways 3", "rest for -1", "yaw", "at -1; rest", "silence 1", MISSING]),
        option("--replay", [MISSING]), option("--record", ["x.csv"]), unknown_option(), spare_positional()]),
    "armband file": (["armband", "--replay", MISSING, "--to", "udp:127.0.0.1:9"], [st.just([])]),
    "armband record": (["armband", "--synthetic", "rest", "--record", "x.csv"], [
        option("--record", ["x.txt", "/proc/x.csv"]), st.just(["--loop"])]),
    "gcs": (["gcs", "--timeout", "0.2"], [
        option("--timeout", number), option("--sysid", BAD_SYSIDS), option("--connect", BAD_CONNECTIONS),
        option("--client", ["qgc"]), unknown_option()], ["clear"]),
    "gcs upload": (["gcs", "--timeout", "0.2", "upload"], [positional_after([], [MISSING, "/proc", "/dev/null"])]),
    "gcs fly": (["gcs", "--timeout", "0.2", "fly"], [
        positional_after([], [MISSING, "/dev/null"]), st.sampled_from([[MISSING, "--max-time", v] for v in number])]),
    "gcs takeoff": (["gcs", "--timeout", "0.2", "takeoff"], [positional_after([], number)]),
    "gcs mode": (["gcs", "--timeout", "0.2", "mode"],
                 [junk_words.filter(lambda w: not w.startswith("-")).map(lambda w: [f"NOMODE{w}"])]),
    "gcs monitor": (["gcs", "--timeout", "0.2", "monitor"], [option("--duration", number)]),
    "gcs param": (["gcs", "--timeout", "0.2", "param"], [st.sampled_from([[], ["fetch"], ["get"], ["set", "X"]])]),
    "gcs mavsdk": (["gcs", "--client", "mavsdk", "--timeout", "0.2"],
                   [st.sampled_from([["param", "list"], ["fly", MISSING], ["mode", "NOMODE"], ["takeoff", "-1"]])]),
    "fc-emulator": (["fc-emulator"], [
        option("--flavour", ["inav", ""]), option("--speed", number), option("--battery", ["-1", "101", "abc", "nan"]),
        option("--airframe", ["no_such_frame"]), option("--sim", BAD_CONNECTIONS), option("--listen", BAD_CONNECTIONS),
        unknown_option()]),
}


def bad_command_line(name):
    """A strategy: the base command line of CASES[name] with one to three of its poisons."""
    base, poisons, *tail = CASES[name]
    positional = name.startswith("gcs ")
    picks = st.lists(st.sampled_from(poisons), min_size=1, max_size=1 if positional else 3)
    return picks.flatmap(lambda chosen: st.tuples(*chosen)).map(
        lambda drawn: [*base, *(word for poison in drawn for word in poison), *(tail[0] if tail else [])])


def refused(argv, capsys) -> tuple[int, str]:
    """Run `quatstack argv` in-process; (exit status, stderr).  Any exception is a traceback."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own exit
        code = exc.code
    return code, capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(CASES))
@settings(max_examples=12, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_bad_arguments_are_refused_in_one_line(name, data, capsys):
    argv = data.draw(bad_command_line(name), label="argv")
    code, err = refused(argv, capsys)
    assert code == 2, (argv, code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, (argv, err)
    assert "error" in lines[0] and "Traceback" not in err, (argv, err)


@pytest.mark.parametrize("argv", [
    ["run", "hover", "--duration", "nan"],
    ["gcs", "--connect", "tcp:host", "arm"],
    ["companion", "--sysid", "0"],
    ["up", "hover", "--speed", "-1"],
    ["armband", "--synthetic", "jump", "--to", "udp:127.0.0.1:9"],
])
def test_as_real_processes_no_traceback(argv):
    proc = subprocess.run([sys.executable, "-m", "missions.cli", *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
