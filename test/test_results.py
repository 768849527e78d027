"""The committed results: every file under results/ belongs to a variant of the generated index, the index and the
README's headline table are what the variants' runs.json make, and every table is what its runs.json makes."""

import importlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from collision_learner.experiment.results import INDEX, Variant, index_text, unindexed, variants

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
BENCH = ROOT / "bench"


def test_every_results_file_belongs_to_a_variant_of_the_index():
    assert variants(RESULTS), "no results committed"
    assert unindexed(RESULTS) == []


def test_the_index_and_the_readmes_headlines_are_made_from_the_committed_runs():
    assert (RESULTS / INDEX).read_text() == index_text(RESULTS), \
        "results/README.md is stale: run .venv/bin/python bench/results_index.py"
    check = subprocess.run([sys.executable, str(BENCH / "results_index.py"), "--check"], capture_output=True,
                           text=True, timeout=120)
    assert check.returncode == 0, check.stderr


@pytest.fixture
def benches(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    return importlib.import_module


@pytest.mark.parametrize("variant", variants(RESULTS), ids=lambda variant: f"{variant.bench}/{variant.name}")
def test_each_table_is_made_again_from_its_runs_alone(benches, variant):
    report = benches(variant.bench).REPORT
    data = json.loads(variant.runs.read_text())
    assert variant.table.read_text() == report.table(data)
    assert data["headline"] == report.headline(data)


def test_a_stray_file_and_a_variant_without_its_table_are_found(tmp_path):
    Variant(tmp_path, "bench", "default").save({"runs": []}, ["bench.py"], "a headline", "0123abcd")
    (tmp_path / "bench" / "default" / "old_table.md").write_text("")
    (tmp_path / INDEX).write_text(index_text(tmp_path))
    assert unindexed(tmp_path) == ["bench/default/old_table.md", "bench/default/table.md"]
    assert "| [bench / default](bench/default/table.md) | a headline | `bench.py` | 0123abcd |" in index_text(tmp_path)


def test_every_relative_link_of_the_readme_and_the_guides_finds_its_file():
    broken = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), RESULTS / INDEX]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if not target.startswith(("http://", "https://")) and not (page.parent / target).exists():
                broken.append(f"{page.relative_to(ROOT)}: {target}")
    assert broken == []
