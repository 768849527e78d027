"""The benches' outputs: a run of other settings writes a results variant of its own, and --report-only before any
run is refused in one line naming the file it looked for."""

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
UNUSED_RISK = "0.37"      # no bench run here uses it, so its files cannot exist


def report_only(bench: str, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "bench" / bench), "--report-only", *options],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("bench, options, variant", [
    ("peers_worlds.py", ("--risk", UNUSED_RISK), f"peers_worlds/risk{UNUSED_RISK}"),
    ("peers_worlds.py", ("--risk", UNUSED_RISK, "--veto-scope", "all"), f"peers_worlds/risk{UNUSED_RISK}_veto-all"),
    ("peers_worlds.py", ("--window", "1", "--risk", UNUSED_RISK), f"peers_worlds/window1_risk{UNUSED_RISK}"),
    ("shield.py", ("--risk", UNUSED_RISK), f"shield/risk{UNUSED_RISK}"),
    ("shield.py", ("--risk", UNUSED_RISK, "--substitute", "random", "--learn-from", "taken", "--weight-decay", "2"),
     f"shield/risk{UNUSED_RISK}_learn-taken_weight-decay2_substitute-random"),
    ("shield.py", ("--movers", "3", "--risk", UNUSED_RISK), f"shield/movers3_risk{UNUSED_RISK}"),
    ("worlds.py", ("--study", "window", "--risk", UNUSED_RISK), f"worlds/study-window_risk{UNUSED_RISK}"),
    ("peers.py", ("--seeds", "3"), "peers/seeds3"),
    ("learning.py", ("--iterations", "7"), "learning/iterations7"),
])
def test_a_report_of_settings_never_run_is_refused_in_one_line_naming_their_own_variant(bench, options, variant):
    done = report_only(bench, *options)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.endswith(f"error: argument --report-only: no {ROOT / 'results' / variant / 'runs.json'} yet; run the "
                         f"bench first")


@pytest.mark.parametrize("options, message", [
    (("--penalty", "-0.5"), "argument --penalty: expected a number at least 0, got '-0.5'"),
    (("--weight-decay", "nan"), "argument --weight-decay: expected a number from 0 to 1000, got 'nan'"),
])
def test_the_shield_bench_refuses_a_bad_setting_in_one_line_naming_it(options, message):
    done = report_only("shield.py", *options)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1].endswith(message)
