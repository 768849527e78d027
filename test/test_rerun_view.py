"""The Rerun view of an in-process run, read back from its .rrd file."""

import json
from collections import Counter

import pytest

from collision_learner.experiment.command import main
from collision_learner.view.rerun_sink import RerunSink
from collision_learner.view.rerun_view import SERIES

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


def test_a_view_of_three_sensors_and_movers_has_every_ray_every_reading_and_every_mover_at_every_step(tmp_path):
    recording = tmp_path / "run.rrd"
    assert main(["--trials", "1", "--iterations", "1", "--eval-steps", "0", "--out", str(tmp_path / "out"),
                 "--rerun-save", str(recording), "--sensors=-45,0,45", "--movers", "3"]) == 0
    records = json.loads((tmp_path / "out" / "results.json").read_text())["trials"][0]["collisions"]
    steps = records[-1]["moves"] - len(records)
    rows = rows_per_entity(recording)
    assert rows["world/ray"] == rows["world/movers"] == steps
    assert rows["readings/right_45"] == rows["readings/forward"] == rows["readings/left_45"] == steps
    instances = Counter()
    for chunk in rerun_chunk.RrdReader(str(recording)).stream():
        batch = chunk.to_record_batch()
        for name in ("Arrows2D:vectors", "Points2D:positions"):
            if chunk.entity_path.lstrip("/") in ("world/ray", "world/movers") and name in batch.schema.names:
                instances.update(len(row) for row in batch.column(name).to_pylist())
    assert instances == Counter({3: 2 * steps})               # three rays and three movers in every row


def test_exactly_one_sink_is_required():
    with pytest.raises(ValueError, match="exactly one Rerun sink"):
        RerunSink()
    with pytest.raises(ValueError, match="exactly one Rerun sink"):
        RerunSink(save="x.rrd", spawn=True)


def test_the_learning_curves_show_the_whole_run_not_a_window_around_the_latest_step():
    import rerun.blueprint as rrb

    from collision_learner.view.rerun_view import default_blueprint

    def views(container):
        for item in container.contents:
            yield from views(item) if isinstance(item, rrb.Container) else [item]

    everything = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                       end=rrb.TimeRangeBoundary.infinite()))
    curves = {view.origin: view for view in views(default_blueprint().root_container)
              if isinstance(view, rrb.TimeSeriesView) and str(view.origin) not in ("veto", "readings")}
    assert set(map(str, curves)) == {"metrics", "errors", "training", "memory", "movements"}
    for origin, view in curves.items():
        assert str(view.properties["TimeAxis"].view_range.pa_array) == str(everything.view_range.pa_array), origin
    # where an event does not decide its outcome the test set's panels give way to the vetoes tested
    undecided = {str(view.origin) for view in views(default_blueprint(outcome_decided=False).root_container)
                 if isinstance(view, rrb.TimeSeriesView) and str(view.origin) not in ("veto", "readings")}
    assert undecided == {"tests", "training", "memory", "movements"}


@pytest.mark.ros
def test_rerun_viz_s_recording_rolls_over_at_its_limit_and_each_file_starts_with_the_map(tmp_path, domain_node,
                                                                                         three_nodes):
    """An endless launch grew its .rrd by 23 MB in 3 minutes: at ``save_limit_mb`` the file rolls over, the earlier
    part moved to run.1.rrd, and the new file begins with the map and the collisions so far."""
    from ros_processes import NodeProcess, spin_until
    environment, node = domain_node
    recording = tmp_path / "run.rrd"
    viewer = NodeProcess("rerun_viz", environment, "-p", f"save:={recording}", "-p", "save_limit_mb:=0.05")
    assert spin_until(node, lambda: node.count_subscribers("range") >= 1, timeout=20), viewer.output()
    nodes = three_nodes()
    try:
        viewer.wait_for_output("reached save_limit_mb (0.05 MB)", timeout=30)
        rolled = viewer.output().count("reached save_limit_mb")
        viewer.wait_for_output(f"its run so far is in {tmp_path / 'run.1.rrd'}", timeout=5)
        assert spin_until(node, lambda: viewer.output().count("reached save_limit_mb") > rolled, timeout=30)
    finally:
        codes = [*nodes.stop(), viewer.stop()]
    assert codes == [0, 0, 0, 0], viewer.output()
    for path in (recording, tmp_path / "run.1.rrd"):
        rows = rows_per_entity(path)
        assert rows["world/obstacles"] >= 1 and rows["world/uav"] >= 1, (path, rows)
        assert path.stat().st_size < 5e6, path.stat().st_size
    assert not list(tmp_path.glob("run.2*"))


@pytest.mark.ros
def test_rerun_viz_shows_the_movers_of_a_step_that_came_after_its_readings(tmp_path, domain_node):
    """The movers travel on a topic of their own, so under load they came after their step's readings, or, to a view
    that matched late, only with a repeat of the step: the view took them at the readings and showed the step
    without them (one row short in CI)."""
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Range
    from uav_collision_msgs.msg import CollisionEvent, SafetyVeto
    from visualization_msgs.msg import Marker, MarkerArray

    from ros_processes import NodeProcess, odometry, range_reading, spin_until
    from uav_grid_sim.motion import Pose
    environment, node = domain_node
    recording = tmp_path / "run.rrd"
    publishers = {name: node.create_publisher(kind, name, 10) for name, kind in (
        ("range", Range), ("odom", Odometry), ("movers", MarkerArray), ("veto", SafetyVeto),
        ("collision", CollisionEvent))}
    viewer = NodeProcess("rerun_viz", environment, "-p", f"save:={recording}")
    try:
        assert spin_until(node, lambda: all(p.get_subscription_count() >= 1 for p in publishers.values()),
                          timeout=20), viewer.output()
        reading = range_reading(5, 0, 1)
        mover = Marker(ns="movers", id=0, type=Marker.CUBE, action=Marker.ADD)
        mover.header.stamp = reading.header.stamp
        mover.pose.position.x = mover.pose.position.y = 3.5
        for name, message in (("range", reading), ("odom", odometry(Pose(12, 12, 0), reading.header.stamp)),
                              ("movers", MarkerArray(markers=[mover])),
                              ("veto", SafetyVeto(header=reading.header, step=1, veto=False, speed=1)),
                              ("collision", CollisionEvent(header=reading.header, step=2, x=12, y=12, speed=1))):
            publishers[name].publish(message)
            spin_until(node, lambda: False, timeout=0.3)      # each in turn: the movers after the readings
    finally:
        code = viewer.stop()
    assert code == 0, viewer.output()
    rows = rows_per_entity(recording)
    assert rows["world/uav"] == rows["world/movers"] == 1, rows
