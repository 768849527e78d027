"""Benchmark of the self-learning loop over many maps (issue 12).

One trial per map, each on its own seed: the default map (seed 0); ``--maps K`` random 25 x 25 maps, with map
and trial seeds from ``--first-map`` (11 by default: maps 1-10 were the ones the settings were chosen on);
and with ``--large``, a 50 x 50 and a 100 x 100 map (obstacles in proportion to the area) and an open
100 x 100 map (no obstacle). Per map: the first iteration with 0 errors on the all-events test set, the
iteration from which it stays at 0, the final errors, collisions and forward share of the 10,000-step
evaluation walk at each speed, the moves, and the wall time.

``--preset`` picks the learner's settings: ``default`` (this project's), ``paper`` (the paper's settings and
the choices of this project before issue 12, so the gain is measured), or both (``--preset both``).

Run: .venv/bin/python bench/learning.py [--maps 20] [--large] [--preset both] [--cluster ADDRESS] [--report-only];
writes results/learning/<variant>/ and prints the main job's wall time (3 trials x 50 iterations).
"""

import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import matplotlib
from harness import Report, add_map_options, at_least, bench_parser, parse_into_variant, save_and_report

from collision_learner.evaluation.report import first_perfect_iteration
from collision_learner.experiment.command import build_parser, run_trials, specs_from_arguments
from collision_learner.experiment.sweep import add_cluster_option
from uav_grid_sim.grid import MapSpec

matplotlib.use("Agg")
from matplotlib import pyplot  # noqa: E402

# "paper": the paper's settings, with the choices it leaves open as this project made them before issue 12; its
# vetoes are never tested, as the paper's are not.
PRESETS = {"default": [], "paper": ["--veto-scope", "known", "--weight-decay", "0", "--min-epochs", "40",
                                    "--min-steps", "160", "--veto-test-budget", "0"]}
DEFAULT_MAP = MapSpec()


def stays_perfect_from(records: list):
    """The iteration from which every later collision's model classified the whole test set right."""
    wrong = [r["iteration"] for r in records if r["metrics"]["misclassified"]]
    last_wrong = wrong[-1] if wrong else 0
    return last_wrong + 1 if records and last_wrong < records[-1]["iteration"] else None


def map_plan(maps: int, first_map: int, large: bool) -> list:
    """(name, MapSpec, seed) of every map of the run."""
    plan = [("default", DEFAULT_MAP, 0)] + [(f"random {k}", DEFAULT_MAP, k) for k in range(first_map, first_map + maps)]
    if large:
        area = DEFAULT_MAP.width * DEFAULT_MAP.height
        for side in (50, 100):
            plan.append((f"{side} x {side}", replace(DEFAULT_MAP, width=side, height=side,
                                                     obstacle_count=DEFAULT_MAP.obstacle_count * side**2 // area), 1))
        plan.append(("open 100 x 100", replace(DEFAULT_MAP, width=100, height=100, obstacle_count=0), 1))
    return plan


def run_preset(preset: str, plan: list, iterations: int, out: str, options: list, cluster: str) -> list:
    arguments = build_parser().parse_args(["--iterations", str(iterations), "--out", out, *PRESETS[preset],
                                           *options])
    template = specs_from_arguments(arguments)[0]
    specs = [replace(template, trial=k + 1, seed=seed, map_seed=seed, map=spec)
             for k, (_, spec, seed) in enumerate(plan)]
    trials = run_trials(specs, jobs=os.cpu_count() or 1, cluster=cluster)
    rows = []
    for (name, spec, seed), trial in zip(plan, trials):
        records = trial["collisions"]
        walks = {w["speed"]: w for w in trial["evaluation"]}
        rows.append({
            "preset": preset, "map": name, "size": f"{spec.width} x {spec.height}", "obstacles": spec.obstacle_count,
            "seed": seed, "first_zero": first_perfect_iteration(records),
            "stays_zero_from": stays_perfect_from(records),
            "final_errors": records[-1]["metrics"]["misclassified"] if records else None,
            "errors_per_collision": [r["metrics"]["misclassified"] for r in records],
            "collisions": len(records), "moves": trial["moves"],
            "seconds": round(trial["learning_seconds"], 1), "stopped_early": trial["stopped_early"],
            "walk_collisions": {s: walks[s]["collisions"] for s in walks},
            "forward_share": {s: round(walks[s]["forward_share"], 4) for s in walks}})
    return rows


def shown(value, iterations: int) -> str:
    return f">{iterations}" if value is None else str(value)


def summary(rows: list, iterations: int) -> dict:
    small = [r for r in rows if r["size"] == "25 x 25"]
    firsts = [r["first_zero"] if r["first_zero"] is not None else iterations + 1 for r in small]
    return {"maps": len(small), "median_first_zero": statistics.median(firsts), "worst_first_zero": max(firsts),
            "zero_by_30_and_stay": sum(r["stays_zero_from"] is not None and r["stays_zero_from"] <= 30 for r in small),
            "final_errors_total": sum(r["final_errors"] or 0 for r in small),
            "walk_collisions_total": sum(sum(r["walk_collisions"].values()) for r in rows),
            "forward_share_mean": {s: round(statistics.mean(r["forward_share"][s] for r in small), 4)
                                   for s in small[0]["forward_share"]}}


def table(rows: list, iterations: int) -> str:
    lines = ["| preset | map | first 0 errors | stays 0 from | final errors | walk collisions (1/2/3) | "
             "forward share (1/2/3) | moves | moves per collision | seconds |", "|" + "---|" * 10]
    for r in rows:
        walks = "/".join(str(r["walk_collisions"][s]) for s in sorted(r["walk_collisions"]))
        shares = "/".join(f"{100 * r['forward_share'][s]:.0f}%" for s in sorted(r["forward_share"]))
        lines.append(f"| {r['preset']} | {r['map']} | {shown(r['first_zero'], iterations)} | "
                     f"{shown(r['stays_zero_from'], iterations)} | "
                     f"{'no collision' if r['final_errors'] is None else r['final_errors']} | {walks} | {shares} | "
                     f"{r['moves']:,} | {r['moves'] // max(r['collisions'], 1):,} | {r['seconds']} |")
    return "\n".join(lines) + "\n"


def plot(rows: list, path: Path) -> None:
    presets = sorted({r["preset"] for r in rows})
    figure, axes = pyplot.subplots(1, len(presets), figsize=(6 * len(presets), 4.5), sharey=True, squeeze=False)
    for axis, preset in zip(axes[0], presets):
        for r in (r for r in rows if r["preset"] == preset):
            errors = r["errors_per_collision"]
            iterations = [(k // 3) + 1 for k in range(len(errors))]
            axis.plot(iterations, [e + 1 for e in errors], linewidth=1,
                      color="black" if r["map"] == "default" else None, alpha=1 if r["size"] != "25 x 25" else 0.6,
                      label=r["map"] if r["size"] != "25 x 25" or r["map"] == "default" else None)
        axis.set_yscale("log")
        axis.set_xlabel("iteration")
        axis.set_title(f"preset {preset}")
        axis.legend(fontsize="small")
    axes[0][0].set_ylabel("misclassified of 24,000, + 1 (log)")
    figure.suptitle("Errors on the all-events test set after each collision learnt, one line per map")
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def main_job_seconds() -> float:
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "collision_learner.experiment.command",
                        "--trials", "3", "--iterations", "50",
                        "--out", out], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return time.perf_counter() - started


def headline(data: dict) -> str:
    preset, numbers = next(iter(sorted(data["summary"].items())))
    maps = numbers["maps"]
    return (f"preset {preset}, {maps} maps of 25 x 25: 0 errors first at iteration {numbers['median_first_zero']:g} "
            f"(median; worst {numbers['worst_first_zero']}), {numbers['zero_by_30_and_stay']} of {maps} at 0 from "
            f"iteration 30 to {data['iterations']}")


def summary_table(data: dict) -> str:
    presets = sorted(data["summary"])
    numbers = [data["summary"][preset] for preset in presets]
    iterations = data["iterations"]

    def row(what, cell) -> str:
        return f"| {what} | " + " | ".join(cell(n) for n in numbers) + " |"
    lines = [f"| on the {numbers[0]['maps']} maps of 25 x 25 | " + " | ".join(f"preset {p}" for p in presets) + " |",
             "|---|" + "---|" * len(presets),
             row("first iteration with 0 errors, median (worst)",
                 lambda n: f"{n['median_first_zero']:g} "
                 f"({'never' if n['worst_first_zero'] > iterations else n['worst_first_zero']})"),
             row(f"maps at 0 errors by iteration 30 and staying there to {iterations}",
                 lambda n: f"{n['zero_by_30_and_stay']} of {n['maps']}"),
             row(f"errors left at iteration {iterations}, all maps together", lambda n: f"{n['final_errors_total']}"),
             row("collisions in the evaluation walks, all maps and speeds", lambda n: f"{n['walk_collisions_total']}"),
             row("forward share of those walks at speeds 1 / 2 / 3", lambda n: " / ".join(
                 f"{100 * share:.0f}%" for _, share in sorted(n["forward_share_mean"].items())))]
    return "\n".join(lines) + "\n"


REPORT = Report(table=lambda data: summary_table(data) + "\n" + table(data["rows"], data["iterations"]),
                headline=headline,
                figure=lambda data, path: plot(data["rows"], path))
MARKED = ("first_map", "maps", "iterations", "large", "preset", "options")


def main() -> None:
    parser = bench_parser(__doc__)
    add_map_options(parser, 11, 20, "random 25 x 25 maps besides the default one (the settings were chosen on "
                    "maps 1-10, so the default reports on others)", lowest_first=1)
    parser.add_argument("--iterations", type=at_least(1), default=50)
    parser.add_argument("--large", action="store_true", help="also 50 x 50, 100 x 100 and an open 100 x 100 map")
    parser.add_argument("--preset", choices=[*PRESETS, "both"], default="default")
    parser.add_argument("--no-main-job", action="store_true", help="skip timing the main job")
    add_cluster_option(parser)
    parser.add_argument("--options", default="", help=(
        "experiment options added to the preset's, to measure one change alone, e.g. \"--weight-decay 0.01\""))
    options, variant = parse_into_variant(parser, "learning", MARKED, REPORT)
    plan = map_plan(options.maps, options.first_map, options.large)
    rows = []
    for preset in (PRESETS if options.preset == "both" else [options.preset]):
        with tempfile.TemporaryDirectory() as out:
            rows += run_preset(preset, plan, options.iterations, out, shlex.split(options.options), options.cluster)
    figures = {"iterations": options.iterations, "options": options.options, "rows": rows,
               "summary": {p: summary([r for r in rows if r["preset"] == p], options.iterations)
                           for p in sorted({r["preset"] for r in rows})}}
    if not options.no_main_job:
        figures["main_job_seconds"] = round(main_job_seconds(), 1)
    save_and_report(variant, figures, REPORT)
    for preset, numbers in figures["summary"].items():
        print(f"{preset}: {numbers}")
    if "main_job_seconds" in figures:
        print(f"main job (3 trials x 50 iterations): {figures['main_job_seconds']} s wall")


if __name__ == "__main__":
    main()
