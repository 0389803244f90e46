"""Scenario loading (one-line errors naming the key) and the `quatstack` command line."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from missions.cli import main
from missions.scenario import builtin_scenarios, load_scenario
from vocabulary.toml_schema import ConfigError

GOOD = """
name = "t"
duration = 2.0
[[vehicles]]
airframe = "thesis_quad"
position = [0.0, 0.0, 1.0]
[vehicles.trajectory]
kind = "hover"
point = [0.0, 0.0, 1.0]
"""


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_every_builtin_scenario_loads():
    assert "thesis_circle" in builtin_scenarios()
    for name in builtin_scenarios():
        assert load_scenario(name).vehicles


@pytest.mark.parametrize("text, key", [
    (GOOD.replace("duration = 2.0", "duraton = 2.0"), "duraton"),
    (GOOD.replace("duration = 2.0", 'duration = "long"'), "duration"),
    (GOOD.replace("duration = 2.0", "duration = -1.0"), "duration"),
    (GOOD.replace('kind = "hover"', 'kind = "spiral"'), "vehicles[0].trajectory.kind"),
    (GOOD.replace("point = [0.0, 0.0, 1.0]", "point = [0.0, 1.0]"), "vehicles[0].trajectory.point"),
    (GOOD.replace("point = [0.0, 0.0, 1.0]", "pont = [0.0, 0.0, 1.0]"), "vehicles[0].trajectory.pont"),
    (GOOD.replace('kind = "hover"', 'knd = "hover"'), "vehicles[0].trajectory.knd: unknown key (did you mean 'kind'?"),
    (GOOD.replace('kind = "hover"', ''), "vehicles[0].trajectory.kind: is required"),
    (GOOD.replace('airframe = "thesis_quad"', 'airframe = "no_such_quad"'), "vehicles[0].airframe"),
    (GOOD + "[vehicles.params]\nSF_KPT_Q = 3.0\n", "SF_KPT_Q"),
    (GOOD + "[vehicles.params]\nSF_KPT_X = -3.0\n", "SF_KPT_X"),
    (GOOD + "[vehicles.mocap]\nnoise = \"laplace\"\n", "vehicles[0].mocap.noise"),
    (GOOD + "[[impulses]]\nvehicle = 3\nstart = 1.0\n", "impulses[0].vehicle"),
    (GOOD + "[control]\nrate = 300.0\n", "control.rate"),
    (GOOD.replace("[[vehicles]]", "[vehicle]"), "vehicle"),
    ("name = 't'\n", "vehicles"),
])
def test_bad_scenarios_give_one_line_errors_naming_the_key(tmp_path, text, key):
    with pytest.raises(ConfigError) as info:
        load_scenario(write(tmp_path, text))
    message = str(info.value)
    assert "\n" not in message
    assert key in message


def test_unreadable_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(write(tmp_path, "name = \n"))


def test_cli_reports_a_typo_without_a_traceback(tmp_path):
    bad = write(tmp_path, GOOD.replace("duration", "duraton"))
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}
    proc = subprocess.run([sys.executable, "-m", "missions.cli", "run", str(bad)], capture_output=True,
                          text=True, env=env, timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "duraton" in proc.stderr


def quatstack(*argv, **options):
    return subprocess.run([sys.executable, "-m", "missions.cli", *argv], capture_output=True, text=True,
                          cwd=Path(__file__).parents[1], timeout=60, **options)


@pytest.mark.parametrize("argv, words", [
    (["--duration", "-1"], "argument --duration: '-1': must be a finite number > 0"),
    (["--duration", "nan"], "argument --duration: 'nan': must be"),
    (["--duration", "0"], "argument --duration: '0': must be"),
    (["--duration", "1"], "--duration 1: the run would end before its metrics window opens (metrics.start = 2 s)"),
    (["--duration", "2.1", "--json", "/proc/x.json"], "--json /proc/x.json: cannot write: "),
    (["--duration", "2.1", "--csv", "/proc/no/x.csv"], "--csv /proc/no/x.csv: cannot write: "),
])
def test_cli_run_refuses_bad_options_in_one_line(argv, words):
    proc = quatstack("run", "hover", "--quiet", *argv)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stderr.strip().count("\n") == 0
    assert words in proc.stderr
    assert proc.stdout == ""  # refused before the run, not after it


def test_a_closed_pipe_ends_a_listing_quietly():
    """`quatstack params | head`: the reader has gone before the listing is written."""
    proc = subprocess.Popen([sys.executable, "-m", "missions.cli", "params"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=Path(__file__).parents[1])
    proc.stdout.close()  # no reader left: every write the listing makes meets EPIPE
    err = proc.stderr.read().decode()
    assert proc.wait(60) == 141 and err == ""


def test_cli_run_writes_json_csv_and_plot(tmp_path, capsys):
    scenario = write(tmp_path, GOOD)
    out = tmp_path / "out"
    code = main(["run", str(scenario), "--json", str(out / "m.json"), "--csv", str(out / "log.csv"),
                 "--plot", str(out / "p.png"), "--duration", "1.5", "--quiet"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "RMS" in printed and "max tilt" in printed
    metrics = json.loads((out / "m.json").read_text())
    vehicle = metrics["vehicles"]["vehicle1"]
    assert vehicle["rms_position_error"] < 0.01 and vehicle["crashed"] is False
    assert metrics["sim_time_s"] == pytest.approx(1.5)
    with (out / "log.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 1.5 * 250 + 1
    for column in ("t", "p_z", "ref_p_z", "est_p_z", "q_w", "ref_q_w", "thrust", "tau_x", "u_0", "u_3"):
        assert column in rows[0]
    assert float(rows[-1]["p_z"]) == pytest.approx(1.0, abs=0.01)
    assert (out / "p.png").stat().st_size > 10_000


def test_cli_param_override_and_unknown_param(tmp_path, capsys):
    scenario = write(tmp_path, GOOD)
    assert main(["run", str(scenario), "--param", "SF_KPT_Q=2", "--quiet"]) == 2
    assert "SF_KPT_Q" in capsys.readouterr().err


def test_cli_listings_and_help(capsys):
    assert main(["airframes"]) == 0
    assert "thesis_quad" in capsys.readouterr().out
    assert main(["scenarios"]) == 0
    assert "thesis_circle" in capsys.readouterr().out
    assert main(["params"]) == 0
    assert "CTL_FF_ACC" in capsys.readouterr().out
    assert main(["run", "--help-scenario"]) == 0
    assert "metrics" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "SCENARIO" in capsys.readouterr().out


def test_the_documented_example_scenario_loads_and_flies(tmp_path):
    import re
    text = (Path(__file__).parents[1] / "docs" / "scenarios.md").read_text()
    example = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    scenario = load_scenario(write(tmp_path, example))
    from missions.runner import run_scenario
    result = run_scenario(scenario, duration=3.0)
    assert not result.metrics["vehicle1"]["crashed"]
    assert result.logs["vehicle1"]["p_z"][-1] > 0.5  # took off

