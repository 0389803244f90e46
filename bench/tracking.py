"""The figures of docs/TRACKING.md, one command per mode.

Run:  .venv/bin/python bench/tracking.py --hopf    [--doc docs/TRACKING.md] [--figures docs/tracking]
                                                   [--duration S] [--only SCENARIO]
      .venv/bin/python bench/tracking.py --orbit   [--workers 2] (the same options)

--hopf flies the HOPF_TRACK scenarios (missions/scenarios/hopf_*.toml) in-process, measures each on the
simulator's truth (missions/track_metrics.py hopf_metrics), writes the table between the HOPF markers
of docs/TRACKING.md (a --doc that does not exist is written with the table alone) and the figures
of HOPF_FIGURES (top views, per-axis responses, stage timelines: missions/track_plots.py) into --figures.
It also flies hopf_static with the thesis's law as printed (CTL_FF_ACC = 0) and with the geometric
controller, for the radius each gives. --duration shortens every flight and --only keeps one scenario
(a check that it runs: the tables then hold that scenario alone).

--orbit flies the ORBIT_PAIR scenarios in-process (missions/scenarios/orbit_*.toml: a static UGV, a
driven UGV, the three hand disturbances, four drones, noisy target reports) on --workers processes,
writes their measured goals between the ORBIT markers of docs/TRACKING.md and for each scenario
<scenario>_top.png, _distances.png, _axes.png (missions/track_plots.py) into --figures.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import re
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from missions import track_plots  # noqa: E402
from missions.plots import save_figure  # noqa: E402
from missions.runner import run_scenario  # noqa: E402
from missions.scenario import load_scenario, resolve_scenario_path, scenario_from_dict  # noqa: E402
from vocabulary.toml_schema import read_toml  # noqa: E402

HOPF_BEGIN = "<!-- tracking:hopf begin (bench/tracking.py --hopf writes this table) -->"
HOPF_END = "<!-- tracking:hopf end -->"
# (label, scenario, controller or None, extra params)
HOPF_RUNS = (
    ("static, two-stage (Fig. 5.4)", "hopf_static", None, {}),
    ("static, three-stage (Fig. 5.5)", "hopf_static3", None, {}),
    ("random points, three-stage (Fig. 5.11)", "hopf_moving", None, {}),
    ("random points, two-stage (Fig. 5.10)", "hopf_moving2", None, {}),
    ("±0.5 m noise, three-stage (§5.1.4)", "hopf_noise", None, {}),
    ("experiment profile, AR.Drone 2, (5.13) (Figs. 5.6-5.7)", "hopf_experiment", None, {}),
    ("static, (5.9) as printed (CTL_FF_ACC = 0)", "hopf_static", None, {"CTL_FF_ACC": 0}),
    ("static, geometric controller", "hopf_static", "geometric", {}),
)
# the figures docs/TRACKING.md shows: scenario -> which of top (view), axes, stages
HOPF_FIGURES = {"hopf_static": ("axes",), "hopf_static3": ("axes", "stages"), "hopf_moving": ("top", "stages"),
                "hopf_moving2": ("top",), "hopf_noise": ("top", "axes"), "hopf_experiment": ("axes",)}


def fly(name: str, controller: str | None, params: dict, duration: float | None):
    path = resolve_scenario_path(name)
    data = read_toml(path)
    drone = data["vehicles"][0]
    drone["params"] = {**drone.get("params", {}), **params}
    if controller:
        drone["controller"] = controller
    if duration is not None:
        data["duration"] = duration
        data.setdefault("metrics", {})["start"] = 0.0
    return run_scenario(scenario_from_dict(data, str(path)))


def _f(value, digits: int = 3) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def hopf_row(label: str, hopf: dict, crashed: bool, target: dict) -> str:
    c, landing = hopf.get("circle", {}), hopf.get("landing", {})
    delays = hopf.get("stage_delays", {})
    radius = f"{_f(c.get('radius_mean'))} ({_f(c.get('radius_min'), 2)}–{_f(c.get('radius_max'), 2)})" if c else "–"
    stages = " → ".join(str(s) for s in hopf.get("stages", {}))
    delay = ", ".join(f"{k} {v:.2f}" for k, v in delays.items()) or "–"
    where = _f(landing.get("touchdown_error")) if landing.get("landed") else "not landed"
    return (f"| {label} | {radius} | {_f(c.get('rate'))} | {_f(c.get('height_mean'), 2)} | {stages} | {delay} | "
            f"{where} | {_f(landing.get('target_speed'), 2)} | {_f(target.get('rms'))} | {'yes' if crashed else 'no'} |")


def hopf(doc: Path, figures: Path, duration: float | None, only: str | None = None) -> str:
    rows = ["| scenario | radius m, mean (min–max) | rate rad/s | height m | stages | stage after command s | "
            "landed, m from the UGV | UGV speed m/s | estimate RMS m | crashed |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    figures.mkdir(parents=True, exist_ok=True)
    for label, name, controller, params in HOPF_RUNS:
        if only is not None and name != only:
            continue
        started = time.perf_counter()
        result = fly(name, controller, params, duration)
        m = result.metrics["drone"]
        rows.append(hopf_row(label, m["hopf"], m["crashed"], m.get("target", {})))
        if not params and controller is None:
            log = result.logs["drone"]
            draw = {"top": lambda: track_plots.hopf_top_view(log, f"{name}: top view (truth)"),
                    "axes": lambda: track_plots.hopf_axes(log, f"{name}: x, y, z against the generator"),
                    "stages": lambda: track_plots.hopf_timeline(log, m["hopf"], f"{name}: stages")}
            for kind in HOPF_FIGURES.get(name, ()):
                save_figure(draw[kind](), figures / f"{name}_{kind}.png")
        print(f"{name:16s} {controller or '':10s} {params or ''} {time.perf_counter() - started:.1f} s", file=sys.stderr)
    table = "\n".join(rows)
    _write_between(doc, HOPF_BEGIN, HOPF_END, table)
    return table


def _write_between(doc: Path, begin: str, end: str, table: str) -> None:
    block = f"{begin}\n{table}\n{end}"
    if doc.exists():
        text = doc.read_text(encoding="utf-8")
        if begin in text and end in text:
            text = re.sub(re.escape(begin) + ".*?" + re.escape(end), lambda _: block, text, flags=re.S)
        else:
            text = text.rstrip() + "\n\n" + block + "\n"
    else:
        text = block + "\n"
    doc.write_text(text, encoding="utf-8")


# -- ORBIT_PAIR (docs/TRACKING.md "ORBIT_PAIR")

ORBIT_SCENARIOS = ("orbit_static", "orbit_moving", "orbit_shoves", "orbit_ring", "orbit_noise")
ORBIT_BEGIN = "<!-- tracking:orbit begin (bench/tracking.py --orbit writes this table) -->"
ORBIT_END = "<!-- tracking:orbit end -->"


def _fmt(value, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def fly_orbit(job) -> tuple[str, dict, list[str]]:
    """One ORBIT_PAIR scenario: (name, its orbit metrics, the figures written)."""
    name, duration, figures = job
    result = run_scenario(load_scenario(name), duration)
    orbit = next(iter(result.metrics.values()))["orbit"]
    if not orbit["planned"]:  # a flight cut shorter than the climb (--duration): nothing to draw
        return name, orbit, []
    written = [str(save_figure(make(result), figures / f"{name}_{kind}.png"))
               for kind, make in (("top", track_plots.orbit_top_view), ("distances", track_plots.orbit_distances),
                                  ("axes", track_plots.orbit_axes))]
    return name, orbit, written


def orbit_table(done: list[tuple[str, dict]]) -> str:
    """The steady-state goals per scenario, then one row per disturbance."""
    lines = ["| scenario | drones | in formation after (s) | d_iT error, max (m) | d_ij error, max (m) | "
             "phase error, max (°) | front vs target, max / RMS (°) | turn rate (rad/s) | closest pair (m) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, m in done:
        if not m["planned"]:
            lines.append(f"| {name} | not every drone planned (still climbing) |" + " |" * 7)
            continue
        lines.append(f"| {name} | {m['drones']} | {_fmt(m['converge_time_s'], 1)} | "
                     f"{_fmt(m.get('steady_target_err_m'), 3)} | {_fmt(m.get('steady_agents_err_m'), 3)} | "
                     f"{_fmt(m.get('steady_phase_err_deg'), 1)} | {_fmt(m.get('steady_bearing_max_deg'), 1)} / "
                     f"{_fmt(m.get('steady_bearing_rms_deg'), 1)} | {_fmt(m.get('steady_rate_rad_s'), 3)} | "
                     f"{_fmt(m['min_separation_m'])} |")
    lines += ["", "| scenario | disturbance (s) | thrown off: d_iT error, max (m) / phase error, max (°) | "
              "back in formation after (s) | closest pair (m) |", "|---|---|---|---|---|"]
    for name, m in done:
        for d in m.get("disturbances", ()):
            lines.append(f"| {name} | {d['start']:g}-{d['end']:g} | {d['max_target_err_m']:.2f} / "
                         f"{d['max_phase_err_deg']:.0f} | {_fmt(d['recovery_s'], 1)} | {d['min_separation_m']:.2f} |")
    return "\n".join(lines)


def orbit_main(args) -> None:
    jobs = [(name, args.duration, Path(args.figures)) for name in ORBIT_SCENARIOS if args.only in (None, name)]
    started = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        done = sorted(pool.imap_unordered(fly_orbit, jobs), key=lambda r: ORBIT_SCENARIOS.index(r[0]))
    print(f"{len(done)} ORBIT_PAIR scenarios in {time.perf_counter() - started:.0f} s")
    text = orbit_table([(name, m) for name, m, _ in done])
    print(text)
    _write_between(Path(args.doc), ORBIT_BEGIN, ORBIT_END, text)
    for _, _, written in done:
        for path in written:
            print(f"wrote {path}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="docs/TRACKING.md's tables and figures")
    parser.add_argument("--hopf", action="store_true", help="the HOPF_TRACK scenarios (§5.1)")
    parser.add_argument("--orbit", action="store_true", help="the ORBIT_PAIR scenarios (§5.2)")
    parser.add_argument("--workers", type=int, default=2, help="--orbit: processes (default 2)")
    parser.add_argument("--doc", default=str(ROOT / "docs" / "TRACKING.md"), help="the page to write the tables into")
    parser.add_argument("--figures", default=str(ROOT / "docs" / "tracking"), help="where the figures go")
    parser.add_argument("--duration", type=float, default=None, help="shorten every flight to S s (a quick check)")
    parser.add_argument("--only", metavar="SCENARIO", help="fly this one scenario (a quick check)")
    args = parser.parse_args(argv)
    if not (args.hopf or args.orbit):
        parser.error("name a mode: --hopf, --orbit")
    known = {name for _, name, _, _ in HOPF_RUNS} if args.hopf else set()
    known |= set(ORBIT_SCENARIOS) if args.orbit else set()
    if args.only is not None and args.only not in known:
        parser.error(f"--only {args.only}: not one of {', '.join(sorted(known))}")
    if args.hopf:
        print(hopf(Path(args.doc), Path(args.figures), args.duration, args.only))
    if args.orbit:
        orbit_main(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
