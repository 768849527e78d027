"""Sweeps on a Ray cluster (``--cluster``): a real head and worker hosts in network namespaces (test/hosts.py), not
a mock, against the same trials run locally."""

import json
import os
import re
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from collision_learner.core.classifier import load_classifier
from collision_learner.core.events import all_events
from hosts import hosts, in_host, kill_everything_in

pytestmark = pytest.mark.cluster

BIN = Path(sys.executable).parent
HEAD_PORT = 6379
TRIALS = ["--trials", "3", "--iterations", "10", "--eval-steps", "300"]
TOTAL = 3 * 10 * 3                                  # collisions over all trials: the bar's total


def ray_environment() -> dict:
    """Ray 2.61 authenticates every node and driver with a token; notice of a lost host comes within seconds."""
    return dict(os.environ, RAY_AUTH_TOKEN=secrets.token_hex(16), RAY_USAGE_STATS_ENABLED="0",
                RAY_health_check_period_ms="500", RAY_health_check_timeout_ms="500",
                RAY_health_check_failure_threshold="4")


def start_node(host: str, environment: dict, temp: Path, cpus: int, head_address: str = None) -> None:
    """``ray start`` in ``host``: the head (without ``head_address``) or a worker joining it."""
    address = f"198.18.0.{int(host[-1]) + 1}"
    role = ["--head", "--port", str(HEAD_PORT), "--include-dashboard", "false"] if head_address is None \
        else ["--address", head_address]
    temp.mkdir(parents=True, exist_ok=True)
    started = subprocess.run([*in_host(host), BIN / "ray", "start", *role, "--node-ip-address", address,
                              "--num-cpus", str(cpus), "--object-store-memory", "80000000", "--temp-dir", str(temp),
                              "--disable-usage-stats"], env=environment, capture_output=True, text=True, timeout=120)
    assert started.returncode == 0, started.stdout + started.stderr


def comparable(results: Path) -> list:
    """The trials of a results.json without what depends on the machine's speed."""
    trials = json.loads(results.read_text())["trials"]
    for trial in trials:
        trial.pop("learning_seconds")
        for record in trial["collisions"]:
            record["training"].pop("seconds", None)
    return trials


def bar_counts(stderr: str) -> list:
    return [int(done) for done in re.findall(rf"\| *(\d+)/{TOTAL} \[", stderr)]


def test_trials_on_a_cluster_give_the_local_numbers_and_a_lost_host_loses_and_repeats_nothing(tmp_path):
    """The head has no CPU, so every trial runs on a worker host. That host is killed (kill -9, every process)
    while the trials run; a second host joins; the trials run again there, and the results are the local
    run's, each trial once, the bar counting each collision once."""
    local = subprocess.run([BIN / "experiment", *TRIALS, "--jobs", "1", "--out", str(tmp_path / "local")],
                           capture_output=True, text=True, timeout=300)
    assert local.returncode == 0, local.stderr
    environment = ray_environment()
    temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))     # short: Ray's socket paths must fit in 107 bytes
    try:
        with hosts(3) as (head, first, second):
            start_node(head, environment, temp / "head", cpus=0)
            head_address = f"198.18.0.1:{HEAD_PORT}"
            start_node(first, environment, temp / "first", cpus=2, head_address=head_address)
            stderr_path = tmp_path / "cluster.err"
            with open(stderr_path, "w") as stderr:
                driver = subprocess.Popen([*in_host(head), BIN / "experiment", *TRIALS, "--cluster", head_address,
                                           "--out", str(tmp_path / "cluster")], env=environment,
                                          stdout=subprocess.PIPE, stderr=stderr, text=True)
            try:
                deadline = time.monotonic() + 120
                while not any(count >= 3 for count in bar_counts(stderr_path.read_text())):
                    assert driver.poll() is None and time.monotonic() < deadline, stderr_path.read_text()
                    time.sleep(0.1)
                kill_everything_in(first)
                at_the_loss = max(bar_counts(stderr_path.read_text()))
                start_node(second, environment, temp / "second", cpus=2, head_address=head_address)
                # A guard against a hang, not a timing: beside two busy benches the trials took more than 240 s.
                output, _ = driver.communicate(timeout=600)
            finally:
                if driver.poll() is None:
                    driver.kill()
                    driver.wait()
            stderr = stderr_path.read_text()
            assert driver.returncode == 0, stderr
    finally:
        shutil.rmtree(temp, ignore_errors=True)
    assert at_the_loss < TOTAL, "the trials were done before the host was lost: nothing was tested"
    counts = bar_counts(stderr)
    assert max(counts) == counts[-1] == TOTAL, counts
    assert comparable(tmp_path / "cluster" / "results.json") == comparable(tmp_path / "local" / "results.json")
    events = all_events(3, 20)[::7]
    for trial in (1, 2, 3):
        on_the_cluster = load_classifier(tmp_path / "cluster" / f"trial_{trial}" / "model.pt")
        here = load_classifier(tmp_path / "local" / f"trial_{trial}" / "model.pt")
        assert np.array_equal(on_the_cluster.predict_proba(events), here.predict_proba(events))


def test_a_run_that_starts_again_adds_to_the_bar_only_past_what_it_had_reported():
    from collision_learner.experiment.sweep import _Tally

    class Bar:
        n = 0

        def update(self, gain):
            self.n += gain
    tally = _Tally(Bar())
    for key, count in [(0, 1), (1, 1), (0, 2), (0, 1), (0, 2), (1, 2), (0, 3)]:    # run 0 lost after 2, again
        tally.report(key, count)
    assert tally.bar.n == 5


def test_a_sweep_with_nothing_left_to_run_yields_nothing_in_processes_and_on_a_cluster_it_never_reaches():
    from collision_learner.experiment.sweep import sweep
    assert list(sweep(print, [], processes=2)) == []
    assert list(sweep(print, [], processes=2, cluster="127.0.0.1:1")) == []   # a closed port


def test_a_cluster_that_does_not_answer_or_a_bad_address_is_refused_in_one_line(tmp_path):
    with socket.socket() as unused:
        unused.bind(("127.0.0.1", 0))
        port = unused.getsockname()[1]
    started = time.monotonic()
    nobody = subprocess.run([BIN / "experiment", "--trials", "1", "--iterations", "1", "--out", str(tmp_path / "a"),
                             "--cluster", f"127.0.0.1:{port}"], capture_output=True, text=True, timeout=120)
    assert nobody.returncode == 1
    assert nobody.stderr.strip().splitlines()[-1] == (f"experiment: no Ray cluster answers at '127.0.0.1:{port}': "
                                                       "Connection refused"), nobody.stderr
    assert time.monotonic() - started < 60 and "Traceback" not in nobody.stderr
    assert not list(tmp_path.iterdir())                  # nothing half-written is left behind
    for options, message in ((["--cluster", "head-without-port"], "argument --cluster: expected 'auto', HOST:PORT "
                                                                  "or ray://HOST:PORT, got 'head-without-port'"),
                             (["--cluster", "auto", "--rerun-spawn"], "argument --cluster: trial 1 may run on "
                                                                      "another host")):
        refused = subprocess.run([BIN / "experiment", "--out", str(tmp_path / "b"), *options], capture_output=True,
                                 text=True, timeout=60)
        assert refused.returncode == 2 and message in refused.stderr.splitlines()[-1], refused.stderr
