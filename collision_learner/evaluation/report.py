"""Table I as the paper prints it: the best precision, recall and accuracy within the first N iterations."""

from dataclasses import dataclass

# The paper's Table I (highest value within 50 iterations, and the iteration it was reached).
PAPER_TABLE_I = {
    "precision": ((1.0, 36), (1.0, 46), (1.0, 39)),
    "recall": ((0.9888, 31), (0.9996, 43), (0.9904, 46)),
    "accuracy": ((0.9986, 36), (0.9999, 44), (0.9990, 46)),
}
METRIC_TITLES = {"precision": "Precision", "recall": "Recall", "accuracy": "Accuracy"}


@dataclass(frozen=True)
class Best:
    value: float
    iteration: int  # the first iteration at which the value was reached


def best_within(records: list, metric: str, iterations: int, lowest: bool = False) -> Best:
    """Highest (or ``lowest``) ``metric`` over the collisions of the first ``iterations`` iterations;
    the first iteration that reached it wins ties. Iteration 0 means no record was in range."""
    best = None
    for record in records:
        value = record["metrics"][metric]
        if record["iteration"] > iterations:
            continue
        if best is None or (value < best.value if lowest else value > best.value):
            best = Best(value, record["iteration"])
    return best or Best(0, 0)


def first_perfect_iteration(records: list):
    """The first iteration after which no test event is misclassified, or None."""
    return next((r["iteration"] for r in records if r["metrics"]["misclassified"] == 0), None)


def table_one(trials: list, iterations: int = 50) -> dict:
    """{metric: [Best per trial]} plus the fewest misclassified events, for ``trials`` as in results.json."""
    table = {metric: [best_within(t["collisions"], metric, iterations) for t in trials] for metric in METRIC_TITLES}
    table["misclassified"] = [best_within(t["collisions"], "misclassified", iterations, lowest=True) for t in trials]
    return table


def _cell(best: Best, percent: bool) -> str:
    if best.iteration == 0:
        return "n/a"
    value = f"{100 * best.value:.2f}%" if percent else f"{best.value:d}"
    return f"{value} ({best.iteration})"


def table_one_markdown(table: dict, iterations: int) -> str:
    count = len(table["precision"])
    lines = [f"Highest value within {iterations} iterations (iteration first reached)", "",
             "| Event type | " + " | ".join(f"Trial {k + 1}" for k in range(count)) + " |",
             "|---|" + "---|" * count]
    for metric, title in METRIC_TITLES.items():
        lines.append(f"| {title} (iter #) | " + " | ".join(_cell(b, True) for b in table[metric]) + " |")
    lines.append("| Fewest misclassified of the test set (iter #) | "
                 + " | ".join(_cell(b, False) for b in table["misclassified"]) + " |")
    lines += ["", "The paper's Table I, for comparison:", "",
              "| Event type | Trial 1 | Trial 2 | Trial 3 |", "|---|---|---|---|"]
    for metric, title in METRIC_TITLES.items():
        lines.append(f"| {title} (iter #) | "
                     + " | ".join(_cell(Best(v, i), True) for v, i in PAPER_TABLE_I[metric]) + " |")
    lines.append("| Fewest misclassified of the test set | 37 | 2 | 21 |")
    return "\n".join(lines) + "\n"


def yardstick_line(measured: dict) -> str:
    """``truth.yardstick``'s numbers in a line."""
    return (f"{measured['collisions_per_1000']:.2f} collisions per 1,000 steps against the ideal veto's "
            f"{measured['ideal_collisions_per_1000']:.2f}, {100 * measured['forward_kept']:.1f}% of its forward moves, "
            f"calibration error {measured['calibration_error']:.3f}: {'safe' if measured['safe'] else 'not safe'}")


def yardstick_markdown(trials: list) -> str:
    """Where an event does not decide its outcome: each trial's training collisions and ``truth.yardstick``."""
    lines = ["With movers or noisy readings an event does not decide its outcome, so the test set's labels mean "
             "nothing: each trial's model walks from each speed beside the ideal veto, which knows the truth, in the "
             "same random streams, and is safe with at most its collisions plus 1 per 10,000 steps and 90% of its "
             "forward moves.",
             "",
             "| trial | seed | training collisions | moves | collisions per 1,000 steps | the ideal veto's | "
             "forward moves / the ideal's | calibration error | safe |", "|---|---|---|---|---|---|---|---|---|"]
    for trial in trials:
        measured = trial.get("yardstick")
        numbers = ("not evaluated (--eval-steps 0)",) + ("",) * 4 if measured is None else (
            f"{measured['collisions_per_1000']:.2f}", f"{measured['ideal_collisions_per_1000']:.2f}",
            f"{measured['forward_kept']:.3f}", f"{measured['calibration_error']:.3f}",
            "yes" if measured["safe"] else "no")
        lines.append(f"| {trial['trial']} | {trial['seed']} | {len(trial['collisions'])} | {trial['moves']} | "
                     + " | ".join(numbers) + " |")
    return "\n".join(lines) + "\n"
