"""The paper's Table I and Fig. 3, as ``experiment`` makes them (3 trials x 50 iterations, seeds 0-2, the paper's
world and this project's defaults), kept as results: every trial's record of each collision learnt, Table I beside
the paper's, and Fig. 3.

Run: .venv/bin/python bench/table_one.py [--trials 3] [--iterations 50] [--report-only]; writes
results/table_one/<variant>/.
"""

import os
import tempfile

from harness import Report, at_least, bench_parser, parse_into_variant, save_and_report

from collision_learner.evaluation.plots import plot_movements
from collision_learner.evaluation.report import table_one, table_one_markdown
from collision_learner.experiment.command import build_parser, run_trials, specs_from_arguments

PAPER = {"trials": 3, "iterations": 50}


def table(data: dict) -> str:
    iterations = min(data["iterations"], 50)
    return table_one_markdown(table_one(data["trials"], iterations), iterations)


def headline(data: dict) -> str:
    firsts = ", ".join(str(trial["first_perfect_iteration"] or "never") for trial in data["trials"])
    seeds = [trial["seed"] for trial in data["trials"]]
    return f"0 errors of the test set first at iterations {firsts} (seeds {seeds[0]}-{seeds[-1]})"


def figure(data: dict, path) -> None:
    plot_movements(data["trials"], path)


REPORT = Report(table=table, headline=headline, figure=figure)


def main() -> None:
    parser = bench_parser(__doc__)
    parser.add_argument("--trials", type=at_least(1), default=PAPER["trials"], help="trials, seeds 0 to N - 1")
    parser.add_argument("--iterations", type=at_least(1), default=PAPER["iterations"], help="iterations a trial")
    options, variant = parse_into_variant(parser, "table_one", ("trials", "iterations"), REPORT)
    with tempfile.TemporaryDirectory() as out:
        arguments = build_parser().parse_args(["--trials", str(options.trials), "--iterations",
                                               str(options.iterations), "--out", out])
        trials = run_trials(specs_from_arguments(arguments), jobs=os.cpu_count() or 1)
    save_and_report(variant, {"iterations": options.iterations, "trials": trials}, REPORT)
    print(variant.table.read_text())


if __name__ == "__main__":
    main()
