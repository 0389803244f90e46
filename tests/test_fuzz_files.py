"""Mutated scenario and airframe files: every built-in one, with hypothesis-drawn damage (a line
deleted or doubled, a value replaced by NaN, inf, a huge or negative number, a string, a list or
a table, the file cut short, stray characters inserted).

Property: loading (and building the world a scenario describes) either works or raises
ConfigError with one line that names the file; never another exception, never a traceback.
`quatstack run FILE` on a file that does not load prints that one line and exits with status 2
(the CLI in-process: argparse and the loading are the same code as in a process).  The damaged
file is left as it was (nothing the user wrote is lost).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from missions.cli import main
from missions.scenario import load_scenario
from sitl.airframe import AIRFRAME_DIR, load_airframe
from sitl.scenario import build_world
from vocabulary.toml_schema import ConfigError

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ["hover", "hopf_static", "formation3", "toss", "gesture_session", "orbit_static", "tumble_campaign",
             "push", "hover_gps"]
AIRFRAMES = sorted(p.stem for p in AIRFRAME_DIR.glob("*.toml"))
POISON = ["nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", "1e999", '"x"', "[]", "{}", "[1, 2]", "true",
          '""', "[nan, nan, nan]", "99999999999999999999"]
FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
VALUE = re.compile(r"^(\s*[A-Za-z_][\w.]*\s*=\s*)(.+?)(\s*(#.*)?)$")


@st.composite
def damaged(draw, text: str) -> str:
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["value", "value", "value", "delete", "double", "cut", "insert"]))
        i = draw(st.integers(0, max(0, len(lines) - 1)))
        if kind == "value":
            valued = [k for k, line in enumerate(lines) if VALUE.match(line)]
            if valued:
                k = draw(st.sampled_from(valued))
                m = VALUE.match(lines[k])
                lines[k] = m.group(1) + draw(st.sampled_from(POISON)) + (m.group(3) or "")
        elif kind == "delete" and lines:
            del lines[i]
        elif kind == "double" and lines:
            lines.insert(i, lines[i])
        elif kind == "cut":
            whole = "\n".join(lines)
            lines = whole[:draw(st.integers(0, len(whole)))].splitlines()
        else:
            junk = draw(st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7e), min_size=1, max_size=8))
            lines.insert(i, junk)
    return "\n".join(lines) + "\n"


def _one_line_naming(exc: Exception, path: Path) -> None:
    text = str(exc)
    assert text and "\n" not in text, repr(text)
    assert path.name in text, text


def _cli_refuses(path: Path, capsys) -> None:
    capsys.readouterr()
    assert main(["run", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("quatstack: error: ") and "Traceback" not in err, err


@pytest.mark.parametrize("name", SCENARIOS)
def test_a_damaged_scenario_loads_or_says_why_in_one_line(name, tmp_path, capsys):
    original = (ROOT / "missions" / "scenarios" / f"{name}.toml").read_text()
    refused = []

    @FUZZ
    @given(text=damaged(original))
    def one(text):
        path = tmp_path / f"{name}_damaged.toml"
        path.write_text(text)
        try:
            build_world(load_scenario(path))
        except ConfigError as exc:
            _one_line_naming(exc, path)
            if not refused:  # the CLI's answer once per scenario (its parser costs 60 ms a call)
                _cli_refuses(path, capsys)
            refused.append(str(exc))
        assert path.read_text() == text

    one()
    assert refused  # the damage drawn did reach the checks


@pytest.mark.parametrize("name", AIRFRAMES)
def test_a_damaged_airframe_loads_or_says_why_in_one_line(name, tmp_path):
    original = (AIRFRAME_DIR / f"{name}.toml").read_text()

    @FUZZ
    @given(text=damaged(original))
    def one(text):
        path = tmp_path / f"{name}_damaged.toml"
        path.write_text(text)
        try:
            airframe = load_airframe(path)
            airframe.px4_order()
        except ConfigError as exc:
            _one_line_naming(exc, path)
        assert path.read_text() == text

    one()


@pytest.mark.parametrize("kind", ["[]", "{}", "[1, 2]", "1", "true"])
def test_a_trajectory_kind_that_is_not_a_name(kind, tmp_path, capsys):
    """Found by the campaign above: `kind = []` raised TypeError (a list cannot be looked up)."""
    path = tmp_path / "bad_kind.toml"
    path.write_text(f'name = "x"\nduration = 1.0\n[[vehicles]]\nairframe = "thesis_quad"\n'
                    f'[vehicles.trajectory]\nkind = {kind}\n')
    with pytest.raises(ConfigError, match=r"vehicles\[0\]\.trajectory\.kind: .* is not one of") as caught:
        load_scenario(path)
    _one_line_naming(caught.value, path)
    _cli_refuses(path, capsys)
