"""Monte-Carlo campaigns of a scenario: the `[campaign]` table, one trial, its row, the outputs.

    campaign = load_campaign("tumble_campaign")            # ConfigError (one line) if anything is wrong
    specs = trial_specs(seed=0, count=40)                  # TrialSpec(index, seed) for each trial
    row = run_trial(campaign, specs[3])                    # fly it: one flat, JSON-able dict

A trial's seed is drawn from numpy's SeedSequence(seed).spawn(count); the trial draws its values
from default_rng(trial seed) in the order of `[campaign.draws]`, and its world seed (sensor
noise, turbulence) is its trial seed. So a trial is fixed by its seed alone, wherever it runs:
`quatstack run SCENARIO --trial SEED` replays it, and the first n trials of a campaign are the
same for any count >= n.

A row (contract E of the campaign issue): `trial` (index), `seed`, `success`, every drawn value
by campaign key (a draw of several values gives one column per index: `vehicles.0.rates[0]`, ...),
and the metrics of vehicle 0 (missions/metrics.py, flattened: `window[0]`, `window[1]`), without
the wall-clock figures (onboard_us_per_step), so a row is the same on every engine and machine.
How trials are run (a process pool, a Dask cluster) is missions/campaign_engines.py's.
"""

from __future__ import annotations

import csv
import json
import math
import operator
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from missions.campaign_draws import Draw, apply_draws, parse_draws, quoted, sample_draws
from missions.scenario import SCENARIO_SCHEMA, Scenario, resolve_scenario_path, scenario_from_dict
from vocabulary.toml_schema import ConfigError, parse, read_toml

SEED_BITS = 53  # trial seeds stay exact in JSON readers that hold numbers as doubles
WALL_CLOCK_METRICS = ("onboard_us_per_step",)  # not the same twice: left out of a row
_COMPARISONS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}
_SUCCESS = re.compile(r"\s*(not\s+)?([A-Za-z_][\w.\[\]]*)\s*(?:(<=|>=|<|>)\s*(\S+))?\s*")


class TrialError(RuntimeError):
    """A trial failed to run (not a flight that went wrong: the code or its input did)."""

    def __init__(self, text: str, seed: int):  # both in args: it crosses process boundaries by pickle
        super().__init__(text, seed)
        self.text, self.seed = text, seed

    def __str__(self) -> str:
        return self.text


@dataclass(frozen=True)
class TrialSpec:
    index: int
    seed: int


@dataclass(frozen=True)
class Success:
    """What makes a trial a success: a metric of vehicle 0 (`crashed`), negated (`not crashed`),
    or compared with a number (`max_position_error < 0.5`)."""
    metric: str
    negate: bool = False
    op: str | None = None
    value: float | None = None

    @classmethod
    def parse(cls, text: str, source: str) -> Success:
        found = _SUCCESS.fullmatch(text)
        bad = found is None or (found.group(1) and found.group(3))
        if not bad and found.group(3):
            try:
                number = float(found.group(4))
            except ValueError:
                bad = True
        if bad:
            raise ConfigError(f"{source}: campaign.success: {text!r} is not METRIC, not METRIC or "
                              f"METRIC < NUMBER (also <=, >, >=)")
        return cls(found.group(2), bool(found.group(1)), found.group(3), number if found.group(3) else None)

    def __call__(self, row: dict) -> bool:
        value = row.get(self.metric)
        if self.op is None:
            return bool(value) != self.negate
        return value is not None and _COMPARISONS[self.op](value, self.value)

    def __str__(self) -> str:
        if self.op is not None:
            return f"{self.metric} {self.op} {self.value:g}"
        return f"not {self.metric}" if self.negate else self.metric


@dataclass(frozen=True)
class Campaign:
    name: str
    source: str
    data: dict  # the scenario file's TOML, with the command line's overrides
    draws: tuple[Draw, ...]
    trials: int  # default count
    success: Success
    summary: dict  # [campaign.summary]


def trial_seeds(seed: int, count: int) -> list[int]:
    """The seeds of trials 0..count-1 of a campaign seeded `seed` (trial i's is the same for any count > i)."""
    children = np.random.SeedSequence(seed).spawn(count)
    return [int(child.generate_state(1, dtype=np.uint64)[0] >> np.uint64(64 - SEED_BITS)) for child in children]


def trial_specs(seed: int, count: int) -> list[TrialSpec]:
    return [TrialSpec(i, s) for i, s in enumerate(trial_seeds(seed, count))]


def _with_overrides(data: dict, controller: str | None, params: dict | None) -> dict:
    vehicles = [dict(v) for v in data.get("vehicles", [])]
    for v in vehicles:
        if controller is not None:
            v["controller"] = controller
        if params:
            v["params"] = {**v.get("params", {}), **params}
    return {**data, "vehicles": vehicles} if vehicles else dict(data)


def load_campaign(name_or_path, controller: str | None = None, params: dict | None = None) -> Campaign:
    """The campaign of a scenario file with a `[campaign]` table; --controller / --param apply to
    every vehicle of every trial. Every draw is tried on the scenario (its bounds, each choice),
    so a key that does not fit is refused here, before any trial."""
    path = resolve_scenario_path(name_or_path)
    source = str(path)
    data = _with_overrides(read_toml(path), controller, params)
    nominal = scenario_from_dict(data, source)  # the whole file, [campaign] included, checked
    if "campaign" not in data:
        raise ConfigError(f"{source}: has no [campaign] table: a campaign needs [campaign.draws] "
                          f"(docs/campaigns.md)")
    table = parse(data["campaign"], SCENARIO_SCHEMA["campaign"].schema, source, "campaign.")
    draws = parse_draws(table["draws"], source)
    for draw in draws:
        for value in _extremes(draw):
            tried = apply_draws(data, (draw,), {draw.key: value}, SCENARIO_SCHEMA, source)
            try:
                scenario_from_dict(tried, source)
            except ConfigError as exc:
                raise ConfigError(f"{source}: {quoted(draw.key)}: the drawn value {value!r} does not fit: "
                                  f"{str(exc).removeprefix(source + ': ')}") from None
    summary = dict(table["summary"])
    numbers = [name for name, value in _draw_columns_of(draws).items() if isinstance(value, float)]
    for key, default in zip(("x", "y"), numbers + [None, None]):
        summary[key] = summary[key] or default  # the first drawn numbers unless the file names columns
    return Campaign(nominal.name, source, data, draws, table["trials"], Success.parse(table["success"], source),
                    summary)


def _extremes(draw: Draw) -> list:
    """Values a draw can take that test its key: the bounds, every choice, the mean, one attitude."""
    p = draw.params
    if draw.dist == "uniform":
        return [p["low"], p["high"]]
    if draw.dist == "normal":
        return [p["mean"]]
    if draw.dist == "choice":
        return list(p["values"])
    n = draw.size
    if draw.dist == "direction":
        return [[p["magnitude"][1]] + [0.0] * (n - 1), [p["magnitude"][0]] * n]
    return [[0.0] * n, [180.0, 90.0, -180.0]]  # so3: the ends of its angles' ranges


def draw_columns(draw: Draw, value) -> dict:
    """A drawn value as row columns: one for a single value, one per target index for several."""
    if not isinstance(value, list):
        return {draw.key: value}
    base = draw.key.rsplit("[", 1)[0] if draw.select is not None else draw.key
    start = draw.select[0] if isinstance(draw.select, tuple) else (draw.select or 0)
    return {f"{base}[{start + i}]": v for i, v in enumerate(value)}


def _draw_columns_of(draws) -> dict:
    """The columns the draws give a row, with the values of one draw (their types tell numbers)."""
    values = sample_draws(draws, np.random.default_rng(0))
    return {name: v for draw in draws for name, v in draw_columns(draw, values[draw.key]).items()}


def trial_scenario(campaign: Campaign, seed: int) -> tuple[Scenario, dict]:
    """The scenario of the trial with this seed, and the values drawn for it (by campaign key)."""
    values = sample_draws(campaign.draws, np.random.default_rng(seed))
    data = apply_draws(campaign.data, campaign.draws, values, SCENARIO_SCHEMA, campaign.source)
    data["seed"] = seed
    try:
        return scenario_from_dict(data, campaign.source), values
    except ConfigError as exc:  # a value past a key's range that the load-time tries did not meet (normal)
        raise ConfigError(f"trial seed {seed}: {exc}") from None


def flatten(name: str, value, out: dict) -> dict:
    """JSON-able scalars only: tables as name.key, lists as name[i], non-finite numbers as None."""
    if isinstance(value, dict):
        for key, item in value.items():
            flatten(f"{name}.{key}" if name else key, item, out)
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            flatten(f"{name}[{i}]", item, out)
    elif isinstance(value, (bool, np.bool_)):
        out[name] = bool(value)
    elif isinstance(value, (int, np.integer)):
        out[name] = int(value)
    elif isinstance(value, (float, np.floating)):
        out[name] = float(value) if math.isfinite(value) else None
    else:
        out[name] = value
    return out


def drawn_columns(campaign: Campaign, values: dict) -> dict:
    """A trial's drawn values (by campaign key) as the columns of its row."""
    return flatten("", {name: v for draw in campaign.draws for name, v in draw_columns(draw, values[draw.key]).items()},
                   {})


def trial_row(campaign: Campaign, spec: TrialSpec, values: dict, metrics: dict) -> dict:
    row = {"trial": spec.index, "seed": spec.seed, "success": False, **drawn_columns(campaign, values)}
    flatten("", {k: v for k, v in metrics.items() if k not in WALL_CLOCK_METRICS}, row)
    row["success"] = campaign.success(row)
    return row


def run_trial(campaign: Campaign, spec: TrialSpec) -> dict:
    """Fly one trial; its row. ConfigError for a drawn value the scenario refuses, TrialError
    (naming the seed) for anything else that stops it."""
    from missions.runner import run_scenario
    scenario, values = trial_scenario(campaign, spec.seed)
    try:
        result = run_scenario(scenario)
    except Exception as exc:  # a bug, but one trial's: say which, so that it can be replayed
        raise TrialError(f"trial {spec.index} (seed {spec.seed}): {type(exc).__name__}: {exc}", spec.seed) from None
    return trial_row(campaign, spec, values, next(iter(result.metrics.values())))


def check_row(campaign: Campaign, row: dict) -> None:
    """The first row names the metrics: the success rule and the summary's columns must be among them."""
    missing = [(key, name) for key, name in (("success", campaign.success.metric),
                                             ("summary.x", campaign.summary["x"]),
                                             ("summary.y", campaign.summary["y"]),
                                             ("summary.metric", campaign.summary["metric"]))
               if name and name not in row]
    if missing:
        key, name = missing[0]
        metrics = ", ".join(k for k in row if k not in ("trial", "seed", "success"))
        raise ConfigError(f"{campaign.source}: campaign.{key}: {name!r} is not a column of a trial's row "
                          f"(columns: {metrics})")


def write_trials(rows: list[dict], out_dir: Path, meta: dict) -> tuple[Path, Path]:
    """DIR/trials.csv (one row per trial; columns the union, in first-seen order; a row without
    a column leaves it empty) and DIR/trials.json ({"campaign": meta, "rows": [...]})."""
    out_dir.mkdir(parents=True, exist_ok=True)
    columns = list(dict.fromkeys(key for row in rows for key in row))
    csv_path, json_path = out_dir / "trials.csv", out_dir / "trials.json"
    with csv_path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)
    json_path.write_text(json.dumps({"campaign": meta, "rows": rows}, indent=1) + "\n")
    return csv_path, json_path
