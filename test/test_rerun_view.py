"""The Rerun view of an in-process run, read back from its .rrd file."""

import json
from collections import Counter

import pytest

from collision_learner.experiment import main
from collision_learner.rerun_sink import RerunSink
from collision_learner.rerun_view import SERIES

rerun_chunk = pytest.importorskip("rerun.chunk")


def rows_per_entity(path) -> Counter:
    rows = Counter()
    for chunk in rerun_chunk.RrdReader(str(path)).stream():
        rows[chunk.entity_path.lstrip("/")] += chunk.num_rows
    return rows


def test_experiment_records_every_step_collision_and_phase(tmp_path):
    recording = tmp_path / "run.rrd"
    assert main(["--trials", "1", "--iterations", "2", "--eval-steps", "0", "--out", str(tmp_path / "out"),
                 "--rerun-save", str(recording)]) == 0
    records = json.loads((tmp_path / "out" / "results.json").read_text())["trials"][0]["collisions"]
    collisions, moves = len(records), records[-1]["moves"]
    rows = rows_per_entity(recording)
    for entity in ("world/uav", "world/heading", "world/ray", "veto/probability"):
        assert rows[entity] == moves - collisions, entity        # every step but the colliding ones
    for entity in (*SERIES, "world/collisions"):
        assert rows[entity] == collisions, entity
    assert rows["log"] == 4 * collisions                         # reset, collision, training start and end
    assert rows["world/obstacles"] == rows["world/start"] == 1


def test_exactly_one_sink_is_required():
    with pytest.raises(ValueError, match="exactly one Rerun sink"):
        RerunSink()
    with pytest.raises(ValueError, match="exactly one Rerun sink"):
        RerunSink(save="x.rrd", spawn=True)
