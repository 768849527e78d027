"""Results as files: JSON written atomically, read back for a bench's --report-only, and the committed results
tree, ``results/<bench>/<variant>/`` (``runs.json``, ``table.md``, a ``figure.png``), with its generated index."""

import json
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

INDEX = "README.md"
RUNS = "runs.json"
TABLE = "table.md"
FIGURE = "figure.png"
INDEX_HEADING = """# Results

Every bench's runs, as data: `results/<bench>/<variant>/` holds `runs.json` (the runs, the command that made
them and the commit it ran at), `table.md` and, where the bench draws one, `figure.png`, both made from
`runs.json` alone: `.venv/bin/python bench/results_index.py --rebuild` makes every table and figure again from the
committed files. This index is generated; `test/test_results.py` fails when it and the files disagree.

| bench / variant | headline | command | commit |
|---|---|---|---|
"""


def write_json(data, path: Path) -> None:
    """Atomically: a crash mid-write leaves the previous file, never a truncated one."""
    temporary = path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(data, indent=1))
    os.replace(temporary, path)


def stored_results(path: Path, parser) -> dict:
    """What a bench wrote to ``path``, for its --report-only; refused in one line where it has not run yet."""
    if not path.is_file():
        parser.error(f"argument --report-only: no {path} yet; run the bench first")
    return json.loads(path.read_text())


def current_commit(root: Path) -> str:
    """The commit the runs were made at, marked ``+changes`` when the work tree differed from it."""
    def git(*arguments):
        return subprocess.run(["git", *arguments], cwd=root, capture_output=True, text=True).stdout.strip()
    commit = git("rev-parse", "--short=12", "HEAD") or "unknown"
    return commit + ("+changes" if git("status", "--porcelain", "--untracked-files=no") else "")


@dataclass(frozen=True)
class Variant:
    """One variant of a bench's results: ``root/bench/name/``."""
    root: Path
    bench: str
    name: str

    @property
    def folder(self) -> Path:
        return self.root / self.bench / self.name

    @property
    def runs(self) -> Path:
        return self.folder / RUNS

    @property
    def table(self) -> Path:
        return self.folder / TABLE

    @property
    def figure(self) -> Path:
        return self.folder / FIGURE

    def save(self, data: dict, command: list, headline: str, commit: str) -> None:
        """The runs with what made them: ``command`` (the bench's command line), ``commit`` and ``headline``, the
        one figure the index shows."""
        self.folder.mkdir(parents=True, exist_ok=True)
        write_json({"command": command, "commit": commit, "headline": headline, **data}, self.runs)

    def load(self, parser) -> dict:
        return stored_results(self.runs, parser)


def variants(root: Path) -> list:
    """Every variant under ``root`` with a ``runs.json``, in order of bench and name."""
    return [Variant(root, runs.parent.parent.name, runs.parent.name) for runs in sorted(root.glob(f"*/*/{RUNS}"))]


def index_text(root: Path) -> str:
    """``results/README.md``: a row per variant, made from its ``runs.json``."""
    rows = []
    for variant in variants(root):
        saved = json.loads(variant.runs.read_text())
        command = " ".join(saved["command"]).replace("|", "\\|")
        rows.append(f"| [{variant.bench} / {variant.name}]({variant.bench}/{variant.name}/{TABLE}) | "
                    f"{saved['headline']} | `{command}` | {saved['commit']} |")
    return INDEX_HEADING + "".join(row + "\n" for row in rows)


def unindexed(root: Path) -> list:
    """Files under ``root`` that belong to no variant of the index, and variants without their table."""
    known = {root / INDEX}
    missing = []
    for variant in variants(root):
        known.update({variant.runs, variant.table, variant.figure})
        missing += [] if variant.table.is_file() else [str(variant.table.relative_to(root))]
    strays = [str(path.relative_to(root)) for path in sorted(root.rglob("*")) if path.is_file() and path not in known]
    return strays + missing
