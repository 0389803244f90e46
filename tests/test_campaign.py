"""Monte-Carlo campaigns (missions/campaign*.py, `quatstack campaign`, `quatstack run --trial`).

The draws are deterministic for a seed and follow their distributions; a small campaign gives the
same rows in-process, on a process pool of two workers and on a real Dask cluster of two worker
processes; `quatstack run --trial SEED` flies a row again to the last digit; a wrong [campaign]
table is one line naming the file and the key; the CLI writes its rows and its figure. The
campaign used is the built-in tumble_campaign shortened to 2 s, so a trial takes ~0.1 s.
"""

from __future__ import annotations

import json
import math
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from missions.campaign import (Success, TrialSpec, check_row, load_campaign, run_trial, trial_scenario, trial_seeds,
                               trial_specs)
from missions.campaign_draws import apply_draws, parse_draws, sample_draws
from missions.campaign_engines import DaskEngine, LocalEngine
from missions.scenario import SCENARIO_DIR, SCENARIO_SCHEMA
from sitl.vec import from_euler, rotate
from vocabulary.toml_schema import ConfigError

ROOT = Path(__file__).resolve().parents[1]
TRIALS = 12


def short_campaign(tmp_path: Path, extra: str = "", name: str = "short.toml") -> Path:
    """tumble_campaign, 2 s long (metrics over the last second), with `extra` lines appended."""
    text = (SCENARIO_DIR / "tumble_campaign.toml").read_text()
    text = text.replace("duration = 4.0", "duration = 2.0").replace("start = 3.0", "start = 1.0")
    path = tmp_path / name
    path.write_text(text + extra)
    return path


def quatstack(*args, cwd=ROOT, env=None, timeout=240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "missions.cli", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env=env)


# ---------------------------------------------------------------- draws


def draws_of(table: dict):
    return parse_draws(table, "test.toml")


def many(draws, n=4000, seed=11) -> list[dict]:
    rng = np.random.default_rng(seed)
    return [sample_draws(draws, rng) for _ in range(n)]


def test_draws_are_deterministic_for_a_seed_and_in_file_order():
    draws = draws_of({"a": {"dist": "uniform", "low": 0.0, "high": 1.0}, "b": {"dist": "so3"},
                      "c": {"dist": "choice", "values": ["x", "y"]}})
    first = [sample_draws(draws, np.random.default_rng(s)) for s in (1, 2, 3)]
    again = [sample_draws(draws, np.random.default_rng(s)) for s in (1, 2, 3)]
    assert first == again and first[0] != first[1]
    assert list(first[0]) == ["a", "b", "c"]


def test_uniform_normal_and_choice_follow_their_distributions():
    values = many(draws_of({"u": {"dist": "uniform", "low": 3.0, "high": 6.0},
                            "n": {"dist": "normal", "mean": -1.0, "std": 0.5},
                            "c": {"dist": "choice", "values": ["pid", 2, True]}}))
    u = np.array([v["u"] for v in values])
    assert u.min() >= 3.0 and u.max() <= 6.0
    assert np.histogram(u, bins=6, range=(3, 6))[0] / len(u) == pytest.approx([1 / 6] * 6, abs=0.025)
    n = np.array([v["n"] for v in values])
    assert n.mean() == pytest.approx(-1.0, abs=0.03) and n.std() == pytest.approx(0.5, abs=0.03)
    chosen = [v["c"] for v in values]
    assert {repr(c) for c in chosen} == {"'pid'", "2", "True"}  # each value as written, its type kept
    assert [chosen.count(c) / len(chosen) for c in ("pid", 2)] == pytest.approx([1 / 3, 1 / 3], abs=0.03)


def test_so3_is_uniform_on_the_sphere_of_every_body_axis():
    """Under the Haar measure every body axis is uniform on the sphere: the inertial z of body z
    (cos of the tilt) is uniform in [-1, 1], and the axes average to zero. Uniform Euler angles
    would fail this (tilts near 90 deg overweighted at the poles' expense)."""
    values = many(draws_of({"att": {"dist": "so3"}}))
    qs = [from_euler(*(math.radians(a) for a in v["att"])) for v in values]
    for axis in ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)):
        vecs = np.array([rotate(q, axis) for q in qs])
        assert np.abs(vecs.mean(axis=0)).max() < 0.03
        assert np.histogram(vecs[:, 2], bins=4, range=(-1, 1))[0] / len(vecs) == pytest.approx([0.25] * 4, abs=0.025)
    roll, pitch, yaw = np.array([v["att"] for v in values]).T
    assert roll.min() >= -180 and roll.max() <= 180 and abs(pitch).max() <= 90 and yaw.min() >= -180


@pytest.mark.parametrize("plane, size", [("xy", 2), ("xyz", 3)])
def test_direction_is_uniform_in_direction_with_a_uniform_length(plane, size):
    values = many(draws_of({"v": {"dist": "direction", "magnitude": [1.0, 2.0], "plane": plane}}))
    vecs = np.array([v["v"] for v in values])
    assert vecs.shape == (len(values), size)
    lengths = np.linalg.norm(vecs, axis=1)
    assert lengths.min() >= 1.0 and lengths.max() <= 2.0 and lengths.mean() == pytest.approx(1.5, abs=0.03)
    units = vecs / lengths[:, None]
    assert np.abs(units.mean(axis=0)).max() < 0.03
    assert np.histogram(units[:, 0], bins=4, range=(-1, 1))[0].min() > 0  # every side reached


def test_trial_seeds_are_distinct_exact_in_json_and_a_prefix_for_any_count():
    seeds = trial_seeds(0, 500)
    assert len(set(seeds)) == 500 and all(0 <= s < 2 ** 53 for s in seeds)
    assert trial_seeds(0, 40) == seeds[:40] and trial_seeds(1, 40) != seeds[:40]


def test_draws_land_where_their_keys_point():
    data = {"vehicles": [{"position": [0.0, 0.0, 3.0]}, {"position": [5.0, 0.0, 1.0]}]}
    draws = draws_of({"vehicles.0.position[2]": {"dist": "uniform", "low": 1.0, "high": 2.0},
                      "vehicles[1].velocity[0:2]": {"dist": "direction", "magnitude": [1.0, 1.0], "plane": "xy"},
                      "vehicles.1.attitude_deg": {"dist": "so3"},
                      "wind.mean[2]": {"dist": "choice", "values": [0.5]}})
    values = sample_draws(draws, np.random.default_rng(4))
    out = apply_draws(data, draws, values, SCENARIO_SCHEMA, "test.toml")
    assert out["vehicles"][0]["position"] == [0.0, 0.0, values["vehicles.0.position[2]"]]
    vx, vy = values["vehicles[1].velocity[0:2]"]
    assert out["vehicles"][1]["velocity"] == [vx, vy, 0.0]  # the file's default (0, 0, 0) filled in first
    assert out["vehicles"][1]["attitude_deg"] == values["vehicles.1.attitude_deg"]
    assert out["wind"] == {"mean": [0.0, 0.0, 0.5]}
    assert data == {"vehicles": [{"position": [0.0, 0.0, 3.0]}, {"position": [5.0, 0.0, 1.0]}]}  # a copy


def test_a_trial_flies_the_values_its_row_reports(tmp_path):
    campaign = load_campaign(short_campaign(tmp_path))
    spec = trial_specs(0, 3)[2]
    scenario, _ = trial_scenario(campaign, spec.seed)
    row = run_trial(campaign, spec)
    vehicle = scenario.vehicles[0]
    assert scenario.seed == spec.seed == row["seed"] and row["trial"] == 2
    assert vehicle.position[2] == row["vehicles.0.position[2]"]
    assert list(vehicle.attitude_deg) == [row[f"vehicles.0.attitude_deg[{i}]"] for i in range(3)]
    assert list(vehicle.rates) == [row[f"vehicles.0.rates[{i}]"] for i in range(3)]
    assert row["success"] == (not row["crashed"]) and row["airframe"] == "crazyflie"
    assert "onboard_us_per_step" not in row  # a wall-clock figure: never the same twice
    json.dumps(row, allow_nan=False)  # flat, JSON-able, no NaN


@pytest.mark.parametrize("rule, row, expected", [
    ("crashed", {"crashed": True}, True), ("not crashed", {"crashed": True}, False),
    ("max_position_error < 0.5", {"max_position_error": 0.2}, True),
    ("max_position_error >= 0.5", {"max_position_error": 0.2}, False),
    ("settling_time_s <= 2", {"settling_time_s": None}, False)])
def test_success_rules(rule, row, expected):
    assert Success.parse(rule, "f.toml")(row) is expected


# ---------------------------------------------------------------- one-line errors


BAD = [  # (lines under [campaign.draws] or a [campaign] key, what the error names)
    ('"vehicles.0.position[2]" = { low = 1.0, high = 2.0 }', 'campaign.draws."vehicles.0.position[2]".dist: is required'),
    ('"vehicles.0.position[2]" = { dist = "gauss" }', "'gauss' is not one of"),
    ('"vehicles.0.position[2]" = { dist = "uniform", low = 1.0 }', '"vehicles.0.position[2]".high: is required'),
    ('"vehicles.0.position[2]" = { dist = "uniform", low = 2.0, high = 1.0 }', "is below low"),
    ('"vehicles.0.position[2]" = { dist = "uniform", lo = 1.0, high = 2.0 }', "did you mean 'low'"),
    ('"vehicles.0.position[2]" = { dist = "normal", mean = 1.0, std = -1.0 }', '.std: -1.0 is below the minimum'),
    ('"vehicles.0.controller" = { dist = "choice", values = [] }', '.values: expected a list of at least one'),
    ('"vehicles.0.positon[2]" = { dist = "uniform", low = 1.0, high = 2.0 }', "positon: unknown key (did you mean 'position'"),
    ('"vehicles.3.position[2]" = { dist = "uniform", low = 1.0, high = 2.0 }', "vehicles has 1 entry, no [3]"),
    ('"vehicles.0.position[7]" = { dist = "uniform", low = 1.0, high = 2.0 }', "has 3 values, no [7]"),
    ('"vehicles.0.attitude_deg[0]" = { dist = "so3" }', "so3 draws 3 values but [0] takes 1"),
    ('"vehicles.0.rates[0:]" = { dist = "uniform", low = 0.0, high = 1.0 }', "a slice needs an end"),
    ('"seed" = { dist = "uniform", low = 0.0, high = 9.0 }', "seed cannot be drawn"),
    ('"vehicles.0.mocap.rate" = { dist = "uniform", low = -5.0, high = 100.0 }',
     "the drawn value -5.0 does not fit: vehicles[0].mocap.rate: -5.0 is below the minimum"),
    ('"vehicles.0.controller" = { dist = "choice", values = ["sliding_mode", "pidd"] }',
     "the drawn value 'pidd' does not fit"),
    ('"vehicles.0.position[2]" = 3.0', "expected a table { dist = ..., ... }"),
]


@pytest.mark.parametrize("line, message", BAD, ids=[b[1][:40] for b in BAD])
def test_a_bad_draw_is_one_line_naming_the_file_and_the_key(tmp_path, line, message):
    path = short_campaign(tmp_path)
    text = path.read_text()
    draws = text[text.index("[campaign.draws]"):text.index("[campaign.summary]")]
    path.write_text(text.replace(draws, f"[campaign.draws]\n{line}\n\n"))
    with pytest.raises(ConfigError) as caught:
        load_campaign(path)
    text = str(caught.value)
    assert "\n" not in text and text.startswith(f"{path}: ") and message in text, text


@pytest.mark.parametrize("old, new, message", [
    ('success = "not crashed"', 'success = "max_position_error <"', "campaign.success: 'max_position_error <' is not"),
    ("trials = 200", "trials = 0", "campaign.trials: 0 is below the minimum"),
    ('success = "not crashed"', 'sucess = "crashed"', "campaign.sucess: unknown key (did you mean 'success'"),
])
def test_a_bad_campaign_key_is_one_line(tmp_path, old, new, message):
    path = short_campaign(tmp_path)
    path.write_text(path.read_text().replace(old, new))
    with pytest.raises(ConfigError) as caught:
        load_campaign(path)
    assert "\n" not in str(caught.value) and message in str(caught.value), str(caught.value)


def test_a_metric_that_no_row_has_stops_the_campaign_at_its_first_trial(tmp_path):
    path = short_campaign(tmp_path)
    path.write_text(path.read_text().replace('metric = "rms_position_error"', 'metric = "rms_positon_error"'))
    campaign = load_campaign(path)
    with pytest.raises(ConfigError, match=r"campaign\.summary\.metric: 'rms_positon_error' is not a column"):
        check_row(campaign, run_trial(campaign, TrialSpec(0, 1)))
    proc = quatstack("campaign", path, "--trials", "3", "--workers", "1", "--quiet", "--out", tmp_path / "out")
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "out" / "trials.csv").exists()


def test_a_scenario_without_campaign_is_refused_by_trial_and_campaign():
    for args in (("run", "hover", "--trial", "5"), ("campaign", "hover", "--trials", "2")):
        proc = quatstack(*args)
        assert proc.returncode == 2 and "has no [campaign] table" in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1


def test_the_dask_engine_without_distributed_names_the_extra(tmp_path):
    """A real process where `import distributed` fails, as on an install without the extra."""
    blocker = tmp_path / "blocker"
    blocker.mkdir()
    (blocker / "distributed.py").write_text("raise ImportError('not installed')\n")
    env = {**os.environ, "PYTHONPATH": f"{blocker}{os.pathsep}{ROOT}"}
    proc = quatstack("campaign", short_campaign(tmp_path), "--trials", "2", "--engine", "dask", "--out",
                     tmp_path / "out", env=env)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == ("quatstack: error: --engine dask needs Dask's distributed, the 'cluster' extra: "
                                   "pip install 'quatstack[cluster]'")


def test_a_scheduler_address_that_is_no_scheduler_is_one_line(tmp_path):
    proc = quatstack("campaign", short_campaign(tmp_path), "--trials", "2", "--engine", "dask", "--scheduler",
                     "nonsense::", "--out", tmp_path / "out")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("quatstack: error: --scheduler nonsense::: cannot reach a Dask scheduler there")
    assert len(proc.stderr.strip().splitlines()) == 1


# ---------------------------------------------------------------- engines


def rows_on(engine, campaign, specs) -> list[dict]:
    with engine:
        return sorted(engine.map(campaign, specs), key=lambda r: r["trial"])


def test_in_process_pool_and_dask_cluster_give_identical_rows(tmp_path):
    from distributed import Client, LocalCluster
    campaign = load_campaign(short_campaign(tmp_path))
    specs = trial_specs(3, TRIALS)
    alone = rows_on(LocalEngine(1), campaign, specs)
    assert [r["trial"] for r in alone] == list(range(TRIALS))
    assert {r["success"] for r in alone} == {True, False}  # a campaign with both outcomes, not a trivial one
    assert rows_on(LocalEngine(2), campaign, specs) == alone
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        pids = client.run(os.getpid)
        assert len(pids) == 2 and os.getpid() not in pids.values()  # two worker processes, not this one
        assert rows_on(DaskEngine(cluster.scheduler_address), campaign, specs) == alone


# ---------------------------------------------------------------- the command line, end to end


def test_campaign_cli_writes_rows_and_summary_and_a_row_replays_exactly(tmp_path):
    path = short_campaign(tmp_path)
    out = tmp_path / "out"
    proc = quatstack("campaign", path, "--trials", "8", "--seed", "4", "--workers", "2", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"trials in [\d.]+ s \([\d.]+ trials/s; local process pool, 2 workers\), seed 4", proc.stdout)
    assert re.search(r"\d+trial/s, success \d+/8", proc.stderr)  # tqdm's bar: the rate and the running success
    doc = json.loads((out / "trials.json").read_text())
    rows = doc["rows"]
    assert [r["trial"] for r in rows] == list(range(8)) and [r["seed"] for r in rows] == trial_seeds(4, 8)
    assert doc["campaign"]["successes"] == sum(r["success"] for r in rows)
    assert f"{doc['campaign']['successes']} of 8" in proc.stdout
    lines = (out / "trials.csv").read_text().splitlines()
    assert len(lines) == 9 and lines[0].split(",")[:4] == ["trial", "seed", "success", "vehicles.0.position[2]"]
    assert (out / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # replay: the printed command line, for the first failure (or the first trial)
    replay = re.search(r"replay trial (\d+) .*: (quatstack run .*)$", proc.stdout, re.M)
    index, command = int(replay.group(1)), shlex.split(replay.group(2))
    assert command[:3] == ["quatstack", "run", str(path)]
    again = quatstack(*command[1:], "--json", tmp_path / "trial.json", "--quiet")
    assert again.returncode == 0, again.stderr
    assert (out / "trial.png").exists() and f"trial seed {rows[index]['seed']}: " in again.stdout
    replayed = json.loads((tmp_path / "trial.json").read_text())["trial_row"]
    assert replayed == {**rows[index], "trial": None}  # every value to the last digit; a seed alone has no index


def test_campaign_overrides_reach_every_trial_and_its_replay(tmp_path):
    path = short_campaign(tmp_path)
    out = tmp_path / "out"
    proc = quatstack("campaign", path, "--trials", "2", "--workers", "1", "--controller", "bounded",
                     "--param", "BD_KT_X=2", "--quiet", "--out", out)
    assert proc.returncode == 0, proc.stderr
    rows = json.loads((out / "trials.json").read_text())["rows"]
    assert {r["controller"] for r in rows} == {"bounded"}
    assert "--controller bounded --param BD_KT_X=2" in proc.stdout


def test_the_documented_cluster_commands_run_a_campaign(tmp_path):
    """docs/campaigns.md's real-cluster block as written (HEAD = this machine, a free port for
    8786, fewer trials): a `dask scheduler`, a `dask worker` of two processes, the campaign on
    them; its rows are those of the local engine."""
    block = re.search(r"```sh\n(dask scheduler.*?)```", (ROOT / "docs" / "campaigns.md").read_text(), re.S).group(1)
    lines = [" ".join(line.split("#", 1)[0].split()) for line in block.splitlines() if line.strip()]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    lines = [line.replace("HEAD", "127.0.0.1").replace("8786", str(port)) for line in lines]
    scheduler, worker, campaign = lines
    dask = [str(Path(sys.executable).parent / "dask")]
    servers = []
    try:
        for line in (scheduler, worker):
            log = (tmp_path / f"{line.split()[1]}.log").open("w")
            servers.append(subprocess.Popen(dask + shlex.split(line)[1:] + ["--no-dashboard"], cwd=tmp_path,
                                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
        words = shlex.split(campaign)
        words[words.index("--trials") + 1] = "6"
        words[words.index("--out") + 1] = str(tmp_path / "cluster")
        proc = quatstack(*words[1:], "--quiet")
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert f"dask cluster at tcp://127.0.0.1:{port}" in proc.stdout
        cluster_rows = json.loads((tmp_path / "cluster" / "trials.json").read_text())["rows"]
    finally:
        for server in reversed(servers):
            os.killpg(server.pid, signal.SIGINT)
            try:
                server.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(server.pid, signal.SIGKILL)
    local = rows_on(LocalEngine(1), load_campaign(words[2]), trial_specs(0, 6))
    assert cluster_rows == local


# ---------------------------------------------------------------- the docs' examples


def test_the_documented_campaign_table_loads_and_flies(tmp_path):
    """docs/campaigns.md's [campaign] block on tumble_campaign's nominal scenario: every kind of
    draw lands, the choice of controller included, and two trials fly."""
    block = re.search(r"```toml\n(\[campaign\].*?)```", (ROOT / "docs" / "campaigns.md").read_text(), re.S).group(1)
    nominal = short_campaign(tmp_path).read_text().split("[campaign]")[0]
    path = tmp_path / "documented.toml"
    path.write_text(nominal + block)
    campaign = load_campaign(path)
    assert [d.dist for d in campaign.draws] == ["uniform", "so3", "direction", "direction", "choice"]
    assert campaign.summary == {"plot": "generic", "x": "vehicles.0.position[2]", "y": "max_tilt_deg",
                                "metric": "rms_position_error"}
    rows = [run_trial(campaign, spec) for spec in trial_specs(0, 2)]
    for row in rows:
        check_row(campaign, row)
        assert row["controller"] == row["vehicles.0.controller"] in ("sliding_mode", "bounded")
        assert math.hypot(row["wind.mean[0]"], row["wind.mean[1]"]) <= 3.0 and "wind.mean[2]" not in row


def test_the_documented_replay_seed_is_trial_0_of_seed_0():
    text = (ROOT / "docs" / "campaigns.md").read_text()
    assert f"quatstack run tumble_campaign --trial {trial_seeds(0, 1)[0]} " in text
