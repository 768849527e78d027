"""Writes results/README.md, the index of every bench's committed results, and the README's headline table, both
from the variants' runs.json; with --rebuild, first makes every variant's table and figure again from its runs.json
(each bench's own ``REPORT``), running nothing.

Run: .venv/bin/python bench/results_index.py [--rebuild] [--check]
"""

import importlib
import json
import sys

from harness import RESULTS, ROOT, bench_parser, write_index

from collision_learner.experiment.results import INDEX, index_text, variants

README = ROOT / "README.md"
BEGIN = "<!-- headline results: written by bench/results_index.py from results/ -->"
END = "<!-- end of headline results -->"
# The README's headline rows: (what, the variant, the guide that says what it means).
HEADLINES = (
    ("The paper's Table I, 3 trials x 50 iterations", "table_one/default", "docs/experiment.md"),
    ("On 21 maps it was never tuned on", "learning/large_preset-both", "docs/experiment.md#on-other-maps"),
    ("One default learner where an event does not decide its outcome, 5 seeds x 3 maps a world", "peers_worlds/default",
     "docs/worlds.md#one-learner-for-every-world-vetoes-that-are-tested"),
    ("The shield on highway-env, which no one here wrote (its own sensors, 4 of 5 actions judged)",
     "shield/world-highway-fast-v0_penalty0.3_substitute-least-feared", "docs/shield.md#on-highway-env"),
    ("A fleet learns together", "fleet/default", "docs/nodes.md#a-fleet-several-uavs-one-learner"),
    ("Training in the C kernel against PyTorch", "training/default", "docs/design-notes.md"),
)


def headline_table() -> str:
    rows = ["| result | headline | guide, data |", "|---|---|---|"]
    for what, variant, guide in HEADLINES:
        runs = RESULTS / variant / "runs.json"
        headline = json.loads(runs.read_text())["headline"] if runs.is_file() else "not run yet"
        rows.append(f"| {what} | {headline} | [guide]({guide}), [results](results/{variant}/table.md) |")
    return "\n".join([BEGIN, *rows, END])


def readme_with_headlines(text: str) -> str:
    start, end = text.index(BEGIN), text.index(END) + len(END)
    return text[:start] + headline_table() + text[end:]


def rebuild() -> None:
    for variant in variants(RESULTS):
        bench = importlib.import_module(variant.bench)
        bench.REPORT.write(variant, json.loads(variant.runs.read_text()))
        print(f"rebuilt {variant.folder.relative_to(ROOT)}")


def main() -> int:
    parser = bench_parser(__doc__)
    parser.add_argument("--rebuild", action="store_true", help="make every table and figure again from runs.json")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 where an index is stale")
    options = parser.parse_args()
    if options.check:
        stale = [name for name, now, written in (
            ("results/README.md", index_text(RESULTS), (RESULTS / INDEX).read_text()),
            ("README.md's headline table", readme_with_headlines(README.read_text()), README.read_text()))
            if now != written]
        print("stale: " + ", ".join(stale) if stale else "both indexes are current", file=sys.stderr)
        return 1 if stale else 0
    if options.rebuild:
        rebuild()
    write_index()
    README.write_text(readme_with_headlines(README.read_text()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
