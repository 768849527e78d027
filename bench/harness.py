"""What every bench shares: its options (maps, seeds, jobs, report-only), the checks on them, the name of a variant
of other settings, and the loop from runs to ``results/<bench>/<variant>/`` (``runs.json``, ``table.md``,
``figure.png``) and the generated index."""

import argparse
import importlib.util
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from collision_learner.experiment.results import INDEX, Variant, current_commit, index_text

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
DEFAULT_VARIANT = "default"


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """The docstring as written, and every option's default in its help."""


def bench_parser(description: str) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(description=description, formatter_class=HelpFormatter)


def at_least(low: int):
    """An argparse type: an integer of at least ``low``, refused in one line naming the value otherwise."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low:
            raise argparse.ArgumentTypeError(f"expected an integer of at least {low}, got {text!r}")
        return value
    return parse


def add_map_options(parser, first_map: int, maps: int, what: str = "random maps", lowest_first: int = 0) -> None:
    """``--first-map`` and ``--maps``: the seeds ``first_map`` to ``first_map + maps - 1``."""
    parser.add_argument("--first-map", type=at_least(lowest_first), default=first_map,
                        help=f"seed of the first of the {what}")
    parser.add_argument("--maps", type=at_least(0), default=maps, help=f"how many {what}")


def map_seeds(options, with_default_map: bool = False) -> list:
    """The seeds ``--first-map`` and ``--maps`` name, after the default map (seed 0) where the bench starts there."""
    return [0] * with_default_map + list(range(options.first_map, options.first_map + options.maps))


def add_seed_option(parser, seeds: int) -> None:
    parser.add_argument("--seeds", type=at_least(1), default=seeds, help="runs of each method a map, seeds 0 to N - 1")


def add_jobs_option(parser, jobs: int = 2) -> None:
    parser.add_argument("--jobs", type=at_least(1), default=jobs, help="runs at once on this machine")


def add_report_only(parser) -> None:
    parser.add_argument("--report-only", action="store_true",
                        help="only write the table and figure again from the variant's committed runs.json")


def require_stable_baselines3(parser, methods, needing=("DQN", "PPO"), instead: str = "") -> None:
    """Refuses, in one line, methods that need the optional peers extra where it is not installed."""
    wanted = sorted(set(needing) & set(methods))
    if wanted and importlib.util.find_spec("stable_baselines3") is None:
        parser.error(f"{' and '.join(wanted)} need stable-baselines3: .venv/bin/pip install -e '.[peers]'"
                     + (f" (or {instead})" if instead else ""))


def collisions_callback(check=None, every: int = 0, after_collisions: bool = False, key: str = "collided"):
    """The stable-baselines3 callback of every RL bench: it notes the step of each collision (``info[key]``)
    and, every ``every`` steps (and after each collision where ``after_collisions``), stops training when
    ``check(steps, collisions)`` says the agent is done."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Collisions(BaseCallback):
        def __init__(self):
            super().__init__()
            self.collided_at, self.last_check = [], 0

        def _on_step(self) -> bool:
            collided = self.locals["infos"][0][key]
            if collided:
                self.collided_at.append(self.num_timesteps)
            if check is None or not (collided and after_collisions or self.num_timesteps - self.last_check >= every):
                return True
            self.last_check = self.num_timesteps
            return not check(self.num_timesteps, len(self.collided_at))
    return Collisions()


def variant_name(options, parser, marked, base: str = "") -> str:
    """A variant's name, marked by each of ``marked`` (Settings, or the dests of a bench's own options) whose value
    is not at the parser's default (``risk0.25``, ``veto-all``: a choice by the flag's first word, ``weight-decay1``,
    ``no-warm-start``, ``preset-both``), so that a run of other settings never writes over the default's; ``base``
    names the part of the bench it ran (``movers4``)."""
    marks = [base] if base else []
    for item in marked:
        name, flag = (item, item.replace("_", "-")) if isinstance(item, str) else \
            (item.name, item.option.removeprefix("--"))
        value = getattr(options, name)
        if value == parser.get_default(name):
            continue
        if isinstance(value, bool):
            marks.append(flag if value else f"no-{flag}")
        elif isinstance(value, (list, tuple)):
            marks.append(f"{flag}{'-'.join(map(str, value))}")
        elif isinstance(item, str) and isinstance(value, str):
            marks.append(f"{flag}-{re.sub(r'[^A-Za-z0-9.]+', '-', value).strip('-')}")
        elif not isinstance(item, str) and item.choices:
            marks.append(f"{flag.split('-')[0]}-{value}")
        else:
            marks.append(f"{flag}{value:g}" if isinstance(value, float) else f"{flag}{value}")
    return "_".join(marks) or DEFAULT_VARIANT


@dataclass(frozen=True)
class Report:
    """What a bench makes of its saved runs: the table, the figure (or none) and the index's headline figure."""
    table: Callable[[dict], str]
    headline: Callable[[dict], str]
    figure: Optional[Callable[[dict, Path], None]] = None

    def write(self, variant: Variant, data: dict) -> None:
        variant.table.write_text(self.table(data))
        if self.figure is not None:
            self.figure(data, variant.figure)
        write_index()


def the_command() -> list:
    """This bench's command line as a user types it from the project's folder."""
    script = Path(sys.argv[0]).resolve()
    shown = script.relative_to(ROOT) if script.is_relative_to(ROOT) else script
    return [".venv/bin/python", str(shown), *sys.argv[1:]]


def save_and_report(variant: Variant, data: dict, report: Report) -> None:
    """The runs with the command that made them and its commit, then the table, the figure and the index, all
    made from the runs as ``runs.json`` holds them, so that ``--report-only`` makes the same again."""
    data = json.loads(json.dumps(data))
    variant.save(data, the_command(), report.headline(data), current_commit(ROOT))
    report.write(variant, data)


def report_only(variant: Variant, parser, report: Report) -> None:
    report.write(variant, variant.load(parser))


def parse_into_variant(parser, bench: str, marked, report: Report, base: str = "") -> tuple:
    """The options and the variant they name (``variant_name``); with --report-only the variant's table and figure
    are written again from its committed runs.json and the bench ends there."""
    add_report_only(parser)
    options = parser.parse_args()
    variant = Variant(RESULTS, bench, variant_name(options, parser, marked, base))
    if options.report_only:
        report_only(variant, parser, report)
        raise SystemExit(0)
    return options, variant


def save_progress(variant: Variant, data: dict) -> None:
    """The runs so far, after each one, so that a crash loses only the runs still going (``--resume`` reads them)."""
    variant.save(data, the_command(), "(unfinished)", current_commit(ROOT))


def write_index() -> None:
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / INDEX).write_text(index_text(RESULTS))
