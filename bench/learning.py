"""Benchmark of the self-learning loop (issue: plain-Python core).

Measures, over --seeds trials on the default map:
  - the iteration at which the all-events test set is first classified without error (median, min, max),
    next to the paper's best (99.99 %, 2 of 24,000 wrong, at iteration 44; it never reached 0);
  - collisions and forward share of the 10,000-step evaluation walk at each speed;
  - wall time of the README's main job, `experiment --trials 3 --iterations 50`, as a subprocess.

Run: .venv/bin/python bench/learning.py [--seeds 10] [--iterations 50]; writes bench/out/learning.json.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from collision_learner.experiment import build_parser, run_trials, specs_from_arguments, write_json


def stays_perfect_from(records: list):
    """The iteration from which every later collision's model classified the whole test set right."""
    wrong = [r["iteration"] for r in records if r["metrics"]["misclassified"]]
    last_wrong = wrong[-1] if wrong else 0
    return last_wrong + 1 if last_wrong < records[-1]["iteration"] else None


def learning_figures(seeds: int, iterations: int, out: str) -> dict:
    arguments = build_parser().parse_args(["--trials", str(seeds), "--iterations", str(iterations), "--out", out])
    started = time.perf_counter()
    trials = run_trials(specs_from_arguments(arguments), jobs=os.cpu_count() or 1)
    firsts = [t["first_perfect_iteration"] for t in trials]
    reached = sorted(f for f in firsts if f is not None)
    # A seed that never reaches 100 % counts as later than every one that does.
    ranked = sorted(f if f is not None else iterations + 1 for f in firsts)
    walks = {speed: [w for t in trials for w in t["evaluation"] if w["speed"] == speed] for speed in (1, 2, 3)}
    return {
        "seeds": seeds, "iterations": iterations, "seconds": time.perf_counter() - started,
        "first_perfect_iteration_per_seed": firsts,
        "reached": len(reached),
        "median": statistics.median(ranked), "min": ranked[0], "max": ranked[-1],
        "final_misclassified_per_seed": [t["collisions"][-1]["metrics"]["misclassified"] for t in trials],
        "perfect_from_then_on_per_seed": [stays_perfect_from(t["collisions"]) for t in trials],
        "evaluation": {speed: {"collisions_per_seed": [w["collisions"] for w in ws],
                               "forward_share_mean": statistics.mean(w["forward_share"] for w in ws)}
                       for speed, ws in walks.items()},
    }


def main_job_seconds() -> float:
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "collision_learner.experiment", "--trials", "3", "--iterations", "50",
                        "--out", out], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--iterations", type=int, default=50)
    options = parser.parse_args()
    folder = Path(__file__).parent / "out"
    folder.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as out:
        figures = learning_figures(options.seeds, options.iterations, out)
    figures["main_job_seconds"] = main_job_seconds()
    write_json(figures, folder / "learning.json")
    limit = options.iterations + 1

    def shown(value):
        return f">{options.iterations}" if value == limit else str(value)

    print(f"seeds: {options.seeds}, {options.iterations} iterations each ({figures['seconds']:.1f} s)")
    print(f"iteration of the first 100.00 % (0 of 24,000 wrong): median {shown(figures['median'])}, "
          f"min {shown(figures['min'])}, max {shown(figures['max'])}; reached by {figures['reached']} seeds; "
          f"per seed {figures['first_perfect_iteration_per_seed']}")
    print("paper's best: 99.99 % (2 wrong) at iteration 44, never 100 %")
    print(f"misclassified after the last iteration, per seed: {figures['final_misclassified_per_seed']}")
    print(f"iteration from which it stays at 100 %, per seed: {figures['perfect_from_then_on_per_seed']}")
    for speed, walk in figures["evaluation"].items():
        print(f"evaluation walk, speed {speed}: collisions per seed {walk['collisions_per_seed']}, "
              f"forward share {100 * walk['forward_share_mean']:.1f} %")
    print(f"main job (3 trials x 50 iterations, 2 cores): {figures['main_job_seconds']:.1f} s wall")


if __name__ == "__main__":
    main()
