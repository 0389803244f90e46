"""The tracking results of docs/TRACKING.md (thesis chapter 5), each table and figure from one command.

Run:  .venv/bin/python bench/tracking.py --orbit      (ORBIT_PAIR, §5.2)
      [--workers 2] [--doc docs/TRACKING.md] [--figures docs/tracking] [--duration S]

--orbit flies the ORBIT_PAIR scenarios in-process (missions/scenarios/orbit_*.toml: a static UGV, a
driven UGV, the three hand disturbances, four drones, noisy target reports), writes their measured goals between the
orbit markers of docs/TRACKING.md (a --doc that does not exist is written with the table alone) and
for each scenario docs/tracking/<scenario>_top.png, _distances.png, _axes.png (missions/
track_plots.py). --duration shortens every flight (a quick check that it runs; the documented
figures are of the scenarios' own durations).
"""

from __future__ import annotations

import argparse
import multiprocessing
import re
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from missions import track_plots  # noqa: E402
from missions.runner import run_scenario  # noqa: E402
from missions.scenario import load_scenario  # noqa: E402

ORBIT_SCENARIOS = ("orbit_static", "orbit_moving", "orbit_shoves", "orbit_ring", "orbit_noise")
ORBIT_BEGIN = "<!-- tracking:orbit begin (bench/tracking.py --orbit writes this table) -->"
ORBIT_END = "<!-- tracking:orbit end -->"


def _fmt(value, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def fly_orbit(job) -> tuple[str, dict, list[str]]:
    """One ORBIT_PAIR scenario: (name, its orbit metrics, the figures written)."""
    name, duration, figures = job
    result = run_scenario(load_scenario(name), duration)
    written = [str(track_plots.save(make(result), figures / f"{name}_{kind}.png"))
               for kind, make in (("top", track_plots.orbit_top_view), ("distances", track_plots.orbit_distances),
                                  ("axes", track_plots.orbit_axes))]
    return name, next(iter(result.metrics.values()))["orbit"], written


def orbit_table(done: list[tuple[str, dict]]) -> str:
    """The steady-state goals per scenario, then one row per disturbance."""
    lines = ["| scenario | drones | in formation after (s) | d_iT error, max (m) | d_ij error, max (m) | "
             "phase error, max (°) | front vs target, max / RMS (°) | turn rate (rad/s) | closest pair (m) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, m in done:
        lines.append(f"| {name} | {m['drones']} | {_fmt(m['converge_time_s'], 1)} | "
                     f"{_fmt(m.get('steady_target_err_m'), 3)} | {_fmt(m.get('steady_agents_err_m'), 3)} | "
                     f"{_fmt(m.get('steady_phase_err_deg'), 1)} | {_fmt(m.get('steady_bearing_max_deg'), 1)} / "
                     f"{_fmt(m.get('steady_bearing_rms_deg'), 1)} | {_fmt(m.get('steady_rate_rad_s'), 3)} | "
                     f"{_fmt(m['min_separation_m'])} |")
    lines += ["", "| scenario | disturbance (s) | thrown off: d_iT error, max (m) / phase error, max (°) | "
              "back in formation after (s) | closest pair (m) |", "|---|---|---|---|---|"]
    for name, m in done:
        for d in m["disturbances"]:
            lines.append(f"| {name} | {d['start']:g}-{d['end']:g} | {d['max_target_err_m']:.2f} / "
                         f"{d['max_phase_err_deg']:.0f} | {_fmt(d['recovery_s'], 1)} | {d['min_separation_m']:.2f} |")
    return "\n".join(lines)


def write_between(doc: Path, begin: str, end: str, text: str) -> None:
    if not doc.exists():
        doc.parent.mkdir(parents=True, exist_ok=True)
        doc.write_text(f"{begin}\n{end}\n")
    content = doc.read_text()
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    if not pattern.search(content):
        raise SystemExit(f"{doc}: no markers ({begin} ... {end})")
    doc.write_text(pattern.sub(lambda _: f"{begin}\n{text}\n{end}", content))


def orbit_main(args) -> None:
    jobs = [(name, args.duration, args.figures) for name in ORBIT_SCENARIOS]
    started = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        done = sorted(pool.imap_unordered(fly_orbit, jobs), key=lambda r: ORBIT_SCENARIOS.index(r[0]))
    print(f"{len(done)} ORBIT_PAIR scenarios in {time.perf_counter() - started:.0f} s")
    text = orbit_table([(name, m) for name, m, _ in done])
    print(text)
    write_between(args.doc, ORBIT_BEGIN, ORBIT_END, text)
    for _, _, written in done:
        for path in written:
            print(f"wrote {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orbit", action="store_true", help="the ORBIT_PAIR scenarios (§5.2)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "TRACKING.md", help="the tables go here")
    ap.add_argument("--figures", type=Path, default=ROOT / "docs" / "tracking", help="the figures go here")
    ap.add_argument("--duration", type=float, default=None, help="s of each flight (default: the scenario's)")
    args = ap.parse_args(argv)
    if not args.orbit:
        ap.error("say which results: --orbit")
    orbit_main(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
