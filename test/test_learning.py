import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from collision_learner.core.classifier import load_classifier
from collision_learner.core.events import COLLISION
from collision_learner.core.learner import iteration_of
from collision_learner.core.memory import EventMemory, load_memory, save_memory
from collision_learner.core.policy import ALL_ACTIONS, SafetyVeto, choose_action
from collision_learner.core.self_learning import SelfLearner, evaluation_walk
from collision_learner.core.training import Trainer, TrainingConfig
from collision_learner.experiment.command import main
from uav_grid_sim.grid import generate_map
from uav_grid_sim.motion import ROTATIONS
from uav_grid_sim.runs import speed_for_run
from uav_grid_sim.world import World


def learn(collisions: int, seed: int = 0) -> tuple:
    learner = SelfLearner(World(generate_map(seed=0)), seed=seed)
    return learner, [learner.learn_next_collision() for _ in range(collisions)]


def test_speed_schedule_and_iterations():
    assert [speed_for_run(k) for k in range(7)] == [1, 2, 3, 1, 2, 3, 1]
    assert [iteration_of(k) for k in range(1, 8)] == [1, 1, 1, 2, 2, 2, 3]


def test_each_collision_is_stored_trained_on_and_counted():
    learner, records = learn(6)
    assert [r.speed for r in records] == [1, 2, 3, 1, 2, 3]
    assert [r.iteration for r in records] == [1, 1, 1, 2, 2, 2]
    assert all(later.moves > earlier.moves for earlier, later in zip(records, records[1:]))
    for record in records:
        assert learner.memory.label(record.event) == COLLISION
        assert record.event[-1] == record.speed and record.event[-2] <= record.speed   # a real collision
        assert record.metrics["true_positives"] + record.metrics["false_negatives"] == 2400
    assert records[-1].collision_events == 6 and records[-1].safe_events == learner.memory.safe_count
    events, labels = learner.memory.arrays()
    assert np.array_equal(labels, (events[:, -2] <= events[:, -1]).astype(int))    # no mislabelled event


def test_same_seed_same_walk_and_numbers_other_seed_differs():
    _, first = learn(4, seed=5)
    _, again = learn(4, seed=5)
    _, other = learn(4, seed=6)
    assert [r.to_dict() | {"training": None} for r in first] == [r.to_dict() | {"training": None} for r in again]
    assert [r.training["loss"] for r in first] == [r.training["loss"] for r in again]
    assert [r.moves for r in first] != [r.moves for r in other]


def test_accuracy_rises_in_a_short_learning_run():
    _, records = learn(24)
    early, late = records[2].metrics["misclassified"], records[-1].metrics["misclassified"]
    assert late < early / 2, (early, late)
    assert records[-1].metrics["accuracy"] > 0.97


def test_training_stops_once_memory_is_fitted_with_margin():
    memory = EventMemory()
    for event in [(5, 4, 3, 1), (9, 8, 7, 2), (4, 3, 1, 1), (6, 5, 2, 2)]:
        memory.store(event, int(event[-2] <= event[-1]))
    learner = SelfLearner(World(generate_map(seed=0)), seed=1)
    trainer = Trainer(learner.classifier.network, TrainingConfig(max_epochs=3000, fit_margin=0.3), seed=1)
    report = trainer.train(*memory.arrays())
    assert report.fitted and report.epochs < 3000
    probabilities = learner.classifier.predict_proba(memory.arrays()[0])
    assert np.all(probabilities[[0, 1]] <= 0.2) and np.all(probabilities[[2, 3]] >= 0.8)


def test_step_budget_ends_the_minimum_before_min_epochs():
    events = np.array([(a, b, c, s) for a in (4, 9) for b in (2, 7, 12) for c in range(1, 18) for s in (1, 2, 3)])
    labels = (events[:, -2] <= events[:, -1]).astype(int)
    assert len(events) == 306                                   # 3 mini-batches of 128
    learner = SelfLearner(World(generate_map(seed=0)), seed=1)
    fit_first = Trainer(learner.classifier.network, TrainingConfig(min_epochs=0, max_epochs=3000), seed=1)
    assert fit_first.train(events, labels).fitted
    budget = Trainer(learner.classifier.network, TrainingConfig(min_epochs=40, min_steps=3, fit_margin=0.0), seed=1)
    assert budget.train(events, labels).epochs == 1             # 3 steps done and still fitted: stop
    epochs_only = Trainer(learner.classifier.network, TrainingConfig(min_epochs=40, min_steps=0, fit_margin=0.0),
                          seed=1)
    assert epochs_only.train(events, labels).epochs == 40


def test_veto_judges_only_the_events_it_was_trained_on_while_gathering():
    learner, _ = learn(3)
    known = next(e for e, in zip(map(tuple, learner.memory.arrays()[0].tolist())) if learner.memory.label(e))
    unknown = (20, 20, 1, 1)
    assert unknown not in learner.memory
    assert learner.veto.decide(known).veto and learner.veto.decide(known).known
    assert not learner.veto.decide(unknown).veto and np.isnan(learner.veto.decide(unknown).probability)
    learner.memory.store(unknown, 0)          # stored since the last phase: explored, not judged...
    decision = learner.veto.decide(unknown)
    assert decision.known and not decision.veto and np.isnan(decision.probability)
    as_the_paper = SafetyVeto(learner.classifier, learner.memory, scope="known").decide(unknown)
    assert as_the_paper.probability == pytest.approx(learner.classifier.predict_proba(np.array([unknown]))[0])
    learner.veto.model_changed()              # ...until the model is trained on it
    assert not np.isnan(learner.veto.decide(unknown).probability)
    judge_all = SafetyVeto(learner.classifier, learner.memory, judge_all=True).decide((20, 20, 2, 1))
    assert judge_all.probability == pytest.approx(learner.classifier.predict_proba(np.array([(20, 20, 2, 1)]))[0])
    rng = np.random.default_rng(0)
    assert {choose_action(True, rng) for _ in range(200)} == set(ROTATIONS)
    assert {choose_action(False, rng) for _ in range(200)} == set(ALL_ACTIONS)
    with pytest.raises(ValueError, match="scope must be one of trained, known, all, got 'every'"):
        SafetyVeto(learner.classifier, learner.memory, scope="every")


def test_the_all_scope_judges_events_never_met_once_the_model_has_learnt_a_collision():
    """Before: explored, as with "trained" (the untrained network's answers are noise); after: judged."""
    learner = SelfLearner(World(generate_map(seed=0)), seed=0, veto_scope="all")
    never_met = (20, 20, 1, 3)
    assert not learner.veto.decide(never_met).judged
    learner.learn_next_collision()
    assert never_met not in learner.memory
    decision = learner.veto.decide(never_met)
    assert decision.judged
    assert decision.probability == pytest.approx(learner.classifier.predict_proba(np.array([never_met]))[0])


def test_an_untrained_network_on_an_open_map_still_learns():
    """In open space every heading reads (20, 20, 20). The untrained network of seed 0 calls that event a
    collision (p = 0.59), so judging it once it is in memory, with vetoes never tested, froze the UAV, turning in
    place for good; tested, the veto is found wrong, and so it is with the default scope too."""
    grid = generate_map(61, 61, obstacle_count=0)
    frozen = SelfLearner(World(grid), seed=0, max_moves_per_collision=5_000, veto_scope="known", test_budget=0)
    assert frozen.classifier.predict_proba(np.array([(20, 20, 20, 1)]))[0] > 0.5
    assert frozen.learn_next_collision() is None
    for learner in (SelfLearner(World(grid), seed=0, max_moves_per_collision=5_000, veto_scope="known"),
                    SelfLearner(World(grid), seed=0, max_moves_per_collision=5_000)):
        assert [learner.learn_next_collision().speed for _ in range(3)] == [1, 2, 3]


def test_the_core_refuses_a_reading_its_model_cannot_take_and_stores_nothing_of_it():
    from collision_learner.core.learner import LearnerCore
    from uav_grid_sim.motion import Pose
    core = LearnerCore()
    for number, reading in enumerate([9, 8, 7, 6], start=1):
        core.observe(number, (reading,), Pose(1, 1, number % 8))
    with pytest.raises(ValueError, match="a reading of 30 cells is outside 1..20"):
        core.observe(5, (30,), Pose(2, 1, 5 % 8))
    assert len(core.memory) == 0


def test_evaluation_walk_counts_steps_forwards_and_collisions():
    learner, _ = learn(3)
    walk = evaluation_walk(World(learner.fleet[0].world.grid), learner.classifier, 2000, speed=3, seed=0)
    assert walk.steps >= 2000 and 0 < walk.forward_moves < walk.steps
    assert walk.collisions >= 0


def test_load_classifier_reproduces_predictions(tmp_path):
    learner, _ = learn(3)
    learner.classifier.save(tmp_path / "model.pt")
    loaded = load_classifier(tmp_path / "model.pt")
    events = learner.test_events[:500]
    assert np.allclose(loaded.predict_proba(events), learner.classifier.predict_proba(events))
    with pytest.raises(ValueError, match="events must have shape \\(N, 4\\)"):
        loaded.predict_proba(np.array([[1, 2, 3]]))
    with pytest.raises(ValueError, match="readings must lie in 1..20, got 0..21"):
        loaded.predict_proba(np.array([[0, 21, 3, 1]]))
    with pytest.raises(ValueError, match=r"events must be whole numbers, got \[5.0, nan, 3.0, 1.0\]"):
        loaded.predict_proba(np.array([[4, 4, 4, 1], [5, np.nan, 3, 1]]))
    with pytest.raises(ValueError, match=r"events must be whole numbers, got \[5.5, 4.0, 3.0, 1.0\]"):
        loaded.predict_proba(np.array([[5.5, 4, 3, 1]]))
    with pytest.raises(ValueError, match="speeds must lie in 1..3, got 1..4"):
        loaded.predict_proba(np.array([[5, 4, 3, 1], [5, 4, 3, 4]]))
    with pytest.raises(ValueError, match="events must be integer readings and speeds, got an array of <U1"):
        loaded.predict_proba(np.array([["a", "b", "c", "d"]]))
    veto = SafetyVeto(loaded, EventMemory(), judge_all=True)     # what it cannot judge, it forbids
    assert all(veto.decide(event).veto for event in [(5, 4, 3, 4), (5, 4, 99, 1), (5, float("nan"), 3, 1)])
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="cannot load classifier from .*junk.pt"):
        load_classifier(tmp_path / "junk.pt")


def test_experiment_writes_every_output_and_they_load(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["--trials", "2", "--iterations", "2", "--eval-steps", "300", "--jobs", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| Accuracy (iter #) |" in printed and "The paper's Table I" in printed
    for name in ("results.json", "table1.md", "fig3_movements.png", "metrics.png", "map.png", "map.txt"):
        assert (out / name).stat().st_size > 0, name
    results = json.loads((out / "results.json").read_text())
    assert [t["seed"] for t in results["trials"]] == [0, 1]
    first = results["trials"][0]
    assert [c["speed"] for c in first["collisions"]] == [1, 2, 3, 1, 2, 3]
    assert set(first["collisions"][0]) >= {"speed", "iteration", "moves", "safe_events", "collision_events",
                                           "training", "metrics"}
    assert [w["speed"] for w in first["evaluation"]] == [1, 2, 3]
    assert all(w["ideal_collisions"] == 0 and w["ideal_forward_share"] > 0 for w in first["evaluation"])
    assert "(the ideal veto: 0 collisions, " in printed       # the paper's world: the ideal is the true veto
    memory = load_memory(out / "trial_1" / "memory.npz")
    assert memory.collision_count == 6
    classifier = load_classifier(out / "trial_1" / "model.pt")
    assert classifier.predict_proba(np.array([[5, 4, 3, 1]])).shape == (1,)


def test_experiment_with_movers_shows_the_world_s_yardstick_not_table_one(tmp_path, capsys):
    """Where an event does not decide its outcome the test set's labels mean nothing: the truth is the yardstick."""
    out = tmp_path / "out"
    assert main(["--movers", "4", "--trials", "1", "--iterations", "2", "--eval-steps", "300", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "Table I" not in printed and "Accuracy" not in printed and "misclassified" not in printed, printed
    assert re.search(r"trial 1 \(seed 0\): 2 iterations, \d+ moves, \d+\.\d\d collisions per 1,000 steps against the "
                     r"ideal veto's \d+\.\d\d, \d+\.\d% of its forward moves, calibration error 0\.\d{3}: (not )?safe",
                     printed), printed
    assert (out / "yardstick.md").is_file() and not (out / "table1.md").exists() and not (out / "metrics.png").exists()
    trial = json.loads((out / "results.json").read_text())["trials"][0]
    assert {"collisions_per_1000", "ideal_collisions_per_1000", "forward_kept", "safe", "calibration_error"} <= \
        set(trial["yardstick"]) and "table1" not in json.loads((out / "results.json").read_text())


@pytest.mark.slow
def test_parallel_trials_give_the_same_numbers_as_sequential(tmp_path):
    arguments = ["--trials", "2", "--iterations", "1", "--eval-steps", "0"]
    main(arguments + ["--jobs", "1", "--out", str(tmp_path / "a")])
    main(arguments + ["--jobs", "2", "--out", str(tmp_path / "b")])

    def strip(trials):
        return [[{k: v for k, v in c.items() if k != "training"} | {"loss": c["training"]["loss"]}
                 for c in t["collisions"]] for t in trials]

    a = json.loads((tmp_path / "a" / "results.json").read_text())["trials"]
    b = json.loads((tmp_path / "b" / "results.json").read_text())["trials"]
    assert strip(a) == strip(b)


@pytest.mark.parametrize("arguments, message", [
    (["--trials", "-1"], "argument --trials: expected a positive integer, got '-1'"),
    (["--iterations", "0"], "argument --iterations: expected an integer from 1 to 1000000, got '0'"),
    (["--window", "21"], "argument --window: expected an integer from 0 to 20, got '21'"),
    (["--eval-steps", "ten"], "argument --eval-steps: expected an integer of 0 or more, got 'ten'"),
    (["--risk", "1.5"], "argument --risk: expected a number above 0 and below 1, got '1.5'"),
    (["--learning-rate", "nan"], "argument --learning-rate: expected a number above 0 and at most 1, got 'nan'"),
    (["--min-epochs", "9", "--max-epochs", "3"], "min_epochs (9) must not exceed max_epochs (3)"),
    (["--obstacles", "400"], "could place only"),
    (["--seed", "-1"], "argument --seed: expected an integer from 0 to 4294967295, got '-1'"),
    (["--seed", str(2**40)], f"argument --seed: expected an integer from 0 to 4294967295, got '{2**40}'"),
    (["--seed", str(2**32 - 1), "--trials", "2"], "needs seeds up to 4294967296, past 4294967295"),
    (["--weight-decay", "-1"], "argument --weight-decay: expected a number from 0 to 1000, got '-1'"),
    (["--veto-scope", "every"],
     "argument --veto-scope: invalid choice: 'every' (choose from 'trained', 'known', 'all')"),
    (["--rerun-save", "/nonexistent/run.rrd"],
     "cannot write '/nonexistent/run.rrd': no writable folder '/nonexistent'"),
])
def test_bad_options_are_named_without_a_traceback(arguments, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(arguments + ["--out", "/nonexistent/never-written"])
    assert exit_.value.code == 2
    error = capsys.readouterr().err
    assert message in error and "Traceback" not in error


def test_map_file_without_start_is_refused(tmp_path, capsys):
    (tmp_path / "map.txt").write_text("....\n.#..\n")
    with pytest.raises(SystemExit):
        main(["--map", str(tmp_path / "map.txt"), "--out", str(tmp_path / "out")])
    assert "found 0 start cells 'S', expected exactly one" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_run_never_mixes_with_an_earlier_one_in_its_out_folder(tmp_path, capsys):
    out = tmp_path / "results"
    arguments = ["--iterations", "1", "--eval-steps", "0", "--jobs", "1", "--out", str(out)]
    assert main(["--trials", "2", *arguments]) == 0
    earlier = (out / "results.json").read_text()
    with pytest.raises(SystemExit) as refused:                 # not over an earlier run without --force
        main(["--trials", "1", *arguments])
    assert refused.value.code == 2 and "holds an earlier run; give a new folder, or --force" in capsys.readouterr().err
    assert (out / "results.json").read_text() == earlier
    assert main(["--trials", "1", "--force", *arguments]) == 0     # fewer trials: no stale trial_2 in it
    assert sorted(p.name for p in out.glob("trial_*")) == ["trial_1"]
    asides = list(tmp_path.glob("results.old-*"))
    assert len(asides) == 1 and (asides[0] / "results.json").read_text() == earlier
    assert (asides[0] / "trial_2" / "model.pt").is_file()
    assert not list(tmp_path.glob(".results.partial-*"))
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path / "a_file")])
    assert "argument --out: " + str(tmp_path / "a_file") + " is a file, not a folder" in capsys.readouterr().err


def test_a_damaged_memory_or_model_file_is_named_in_one_error(tmp_path):
    learner, _ = learn(3)
    save_memory(learner.memory, tmp_path / "memory.npz")
    events, labels = learner.memory.arrays()
    (tmp_path / "corrupt.npz").write_bytes((tmp_path / "memory.npz").read_bytes()[:100])
    np.savez(tmp_path / "short.npz", events=events, labels=labels[:-1])
    with pytest.raises(ValueError, match="cannot load a memory from .*corrupt.npz"):
        load_memory(tmp_path / "corrupt.npz")
    with pytest.raises(ValueError, match=f"short.npz' holds {len(events)} events but {len(events) - 1} labels"):
        load_memory(tmp_path / "short.npz")
    learner.classifier.save(tmp_path / "model.pt")
    saved = torch.load(tmp_path / "model.pt", weights_only=True)
    saved["config"]["hidden_size"] = 7                        # a config its weights do not fit
    torch.save(saved, tmp_path / "mismatch.pt")
    with pytest.raises(ValueError, match="mismatch.pt' is not a whole collision classifier: Error"):
        load_classifier(tmp_path / "mismatch.pt")


def descendants(pid: int) -> set:
    children = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


@pytest.mark.slow
def test_sigterm_to_a_parallel_experiment_leaves_no_process_behind(tmp_path):
    run = subprocess.Popen([sys.executable, "-m", "collision_learner.experiment.command", "--trials", "2",
                            "--jobs", "2", "--iterations", "30", "--out", str(tmp_path / "out")],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while len(descendants(run.pid)) < 2 and time.monotonic() < deadline:     # the two workers
        time.sleep(0.2)
    time.sleep(2)
    helpers = descendants(run.pid)
    assert len(helpers) >= 2, helpers
    run.send_signal(signal.SIGTERM)
    _, error = run.communicate(timeout=60)
    assert "interrupted" in error and "Traceback" not in error, error
    assert_what_was_kept_is_there(error, tmp_path)

    def running(pid):          # a zombie has ended; only its parent's reaping is left
        try:
            return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return False

    deadline = time.monotonic() + 15
    while any(map(running, helpers)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [pid for pid in helpers if running(pid)], error


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.5, 1.5, 3.0])
def test_ctrl_c_in_a_terminal_ends_the_experiment_in_one_line_whenever_it_comes(tmp_path, delay):
    """A terminal's Ctrl-C reaches the whole process group: the pool's workers in their start-up used to die with
    tracebacks of their own (or leave a broken pipe), and one during torch's import another. The workers ignore
    it; this process sees it whenever it comes, once (a manager process whose start it waited out used to hide
    one that came at 1.5 s)."""
    run = subprocess.Popen([str(Path(sys.executable).parent / "experiment"), "--trials", "2", "--iterations", "30",
                            "--eval-steps", "0", "--out", str(tmp_path / "out")], stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True, start_new_session=True,
                           preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(delay)
    os.killpg(run.pid, signal.SIGINT)
    try:
        printed, _ = run.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(run.pid, signal.SIGKILL)
        printed, _ = run.communicate()
        pytest.fail(f"one Ctrl-C at {delay} s did not end the experiment within 30 s:\n{printed}")
    assert run.returncode == 130 and "interrupted" in printed, printed
    assert "Traceback" not in printed and "Error" not in printed, printed
    assert_what_was_kept_is_there(printed, tmp_path)


def assert_what_was_kept_is_there(printed: str, folder: Path) -> None:
    """An interrupted run names a results.json that is there, or leaves no partial folder behind."""
    named = re.search(r"finished trials are in (\S+)", printed)
    if named:
        assert Path(named[1]).is_file(), printed
    else:
        assert not list(folder.glob(".out.partial-*")), printed


PRESS_DURING_NUMPY_START = """
import importlib.abc, os, signal, sys

class PressCtrlC(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "numpy._core.multiarray":        # numpy's C core loads next: a Ctrl-C there broke it for good
            os.kill(os.getpid(), signal.SIGINT)
        return None

sys.meta_path.insert(0, PressCtrlC())
sys.argv = ["experiment", "--trials", "1", "--iterations", "1", "--eval-steps", "0", "--out", sys.argv[1]]
from collision_learner.experiment.entry import experiment
code = experiment()
print("imported whole:", "collision_learner.experiment.command" in sys.modules)
sys.exit(code)
"""


@pytest.mark.slow
def test_a_ctrl_c_during_the_imports_is_held_until_they_are_done(tmp_path):
    """Torch and numpy load C code that a KeyboardInterrupt inside cannot leave cleanly (an abort, or numpy
    half-loaded); the press is held and acted on once they are in. The child starts with SIGINT at its default, as
    from a terminal: one ignored by whatever started pytest (a background job of a script) would be inherited."""
    run = subprocess.run([sys.executable, "-c", PRESS_DURING_NUMPY_START, str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert run.returncode == 130 and "imported whole: True" in run.stdout, run.stdout + run.stderr
    assert run.stderr.strip() == "experiment: interrupted" and not (tmp_path / "out").exists(), run.stderr


def test_a_window_whose_every_event_is_too_many_is_tested_on_the_sampled_events():
    """20^5 x 3 events would be 9.6 million: the test set is the 24,000 sampled ones, as for several sensors."""
    from collision_learner.core.learner import LearnerCore
    from collision_learner.core.model import ModelConfig
    core = LearnerCore(ModelConfig(window_length=5))
    assert core.test_events.shape == (24_000, 6)
    assert core.evaluate().total == 24_000
