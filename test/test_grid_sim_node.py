"""grid_sim as a separate process over real DDS, against the plain-Python world."""

import math
import os

import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Odometry  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import Range  # noqa: E402
from uav_collision_msgs.msg import CollisionEvent  # noqa: E402
from uav_collision_msgs.srv import Reset  # noqa: E402

from ros_processes import EXECUTABLES, ROOT, NodeProcess, call_service, join_domain, ros_environment, spin_until  # noqa: E402
from uav_collision_common.endpoints import latched_qos  # noqa: E402
from uav_grid_sim.grid import parse_map  # noqa: E402
from uav_grid_sim.motion import Action  # noqa: E402
from uav_grid_sim.sensor import parse_sensors  # noqa: E402
from uav_grid_sim.wire import Command, fill_twist, message_step, range_limits, range_metres, step_motion  # noqa: E402
from uav_grid_sim.world import World  # noqa: E402

pytestmark = pytest.mark.ros

MAP = "..#....\n.......\n.......\n.S.....\n.......\n"   # 7 x 5, start (1, 1) facing east, one block at (2, 4)
LEFT, RIGHT = Command(Action.ROTATE_LEFT), Command(Action.ROTATE_RIGHT)


def forward(speed):
    return Command(Action.FORWARD, speed)


class Probe:
    """The test's own node: publishes cmd_vel, calls reset, records what grid_sim publishes."""

    def __init__(self):
        self.node = rclpy.create_node("probe")
        self.ranges, self.odoms, self.collisions, self.maps = [], [], [], []
        self.node.create_subscription(Range, "range", self.ranges.append, 10)
        self.node.create_subscription(Odometry, "odom", self.odoms.append, 10)
        self.node.create_subscription(CollisionEvent, "collision", self.collisions.append, 10)
        self.node.create_subscription(OccupancyGrid, "map", self.maps.append, latched_qos(1))
        self.commands = self.node.create_publisher(Twist, "cmd_vel", 10)
        self.reset_client = self.node.create_client(Reset, "reset")

    def spin_until(self, condition, timeout=5.0) -> bool:
        return spin_until(self.node, condition, timeout)

    def send(self, command=None, **fields):
        twist = fill_twist(Twist(), command, 1.0) if command is not None else Twist()
        for path, value in fields.items():
            group, axis = path.split("_")
            setattr(getattr(twist, group), axis, value)
        self.commands.publish(twist)

    def step(self, command):
        """Send one command and wait for the reading and odometry of the step it causes (not a repeat of the
        step before: ``repeat_after``)."""
        before = self.latest_step()
        self.send(command)
        assert self.spin_until(lambda: self.latest_step() > before), f"no reading after {command}"
        return self.ranges[-1], self.odoms[-1]

    def latest_step(self) -> int:
        """The step of the latest reading and odometry both in (-1 before any)."""
        if not (self.ranges and self.odoms):
            return -1
        return min(message_step(self.ranges[-1]), message_step(self.odoms[-1]))

    def reset(self):
        return call_service(self.node, self.reset_client, Reset.Request())

    def stop_repeats(self) -> None:
        """grid_sim's repeat_after set to 0: in lockstep it publishes only on a command or a reset."""
        parameters = self.node.create_client(SetParameters, "grid_sim/set_parameters")
        off = Parameter("repeat_after", Parameter.Type.DOUBLE, 0.0).to_parameter_msg()
        assert call_service(self.node, parameters, SetParameters.Request(parameters=[off])).results[0].successful

    def subscribe_unmatchable(self) -> None:
        """A range subscriber asking transient local of the volatile range, which never matches, once grid_sim's
        graph shows it."""
        self.node.create_subscription(Range, "range", lambda reading: None, latched_qos(1))
        spin_until(self.node, lambda: False, timeout=1.0)

    def first_reading(self, process) -> None:
        """Resets until the reading and odometry of the reset arrive: grid_sim may match this node's
        subscriptions a moment after this node sees its service."""
        for _ in range(10):
            self.reset()
            if self.spin_until(lambda: self.ranges and self.odoms, timeout=1.0):
                return
        raise AssertionError(f"no reading from grid_sim after 10 resets:\n{process.output()}")


@pytest.fixture(scope="module")
def ros(tmp_path_factory):
    environment = ros_environment(tmp_path_factory.mktemp("ros_log"))
    join_domain(environment)
    rclpy.init()
    yield environment
    rclpy.shutdown()


@pytest.fixture
def sim(ros, tmp_path):
    map_file = tmp_path / "map.txt"
    map_file.write_text(MAP)
    process = NodeProcess("grid_sim", ros, "-p", f"map_file:={map_file}")
    probe = Probe()
    assert probe.spin_until(lambda: probe.maps and probe.reset_client.service_is_ready(), timeout=15), process.output()
    probe.first_reading(process)                   # a known first reading, whatever was missed at start-up
    yield probe, process
    probe.node.destroy_node()
    assert process.stop() == 0, process.output()


def yaw(odom):
    return 2 * math.atan2(odom.pose.pose.orientation.z, odom.pose.pose.orientation.w) % (2 * math.pi)


def test_twists_move_the_uav_and_range_and_odom_agree_with_the_core(sim):
    probe, _ = sim
    world = World(parse_map(MAP))
    last_step = message_step(probe.ranges[-1])
    for command in [LEFT, forward(2), RIGHT, RIGHT, forward(1), RIGHT, RIGHT, forward(2), LEFT]:
        before = world.pose
        expected = world.step(command.action) if command.action != Action.FORWARD else (
            world.set_speed(command.speed) or world.step(command.action))
        reading, odom = probe.step(command)
        heading = expected.pose.heading
        assert not expected.collided
        # REP 117: metres along the ray, a diagonal cell sqrt(2) away; the farthest detection is 19 cells
        assert reading.range == pytest.approx(range_metres(expected.readings[0], heading, 1.0, 20))
        assert (reading.min_range, reading.max_range) == pytest.approx(range_limits(heading, 1.0, 20))
        assert (odom.pose.pose.position.x, odom.pose.pose.position.y) == pytest.approx(
            (expected.pose.x + 0.5, expected.pose.y + 0.5))
        assert yaw(odom) == pytest.approx(heading * math.pi / 4)
        # the motion of the step, in metres and radians per second of simulated time (a step is 0.1 s)
        assert (odom.twist.twist.linear.x, odom.twist.twist.angular.z) == pytest.approx(
            step_motion(before, expected.pose, 1.0))
        step = message_step(reading)
        assert step == last_step + 1 and odom.header.stamp == reading.header.stamp
        last_step = step
    assert (reading.header.frame_id, odom.header.frame_id, odom.child_frame_id) == ("range_sensor", "odom", "base_link")


def test_forward_into_a_wall_collides_and_freezes_the_world_until_reset(sim):
    probe, process = sim
    for _ in range(4):
        reading, _ = probe.step(LEFT)                # now facing west, the edge 2 cells away
    assert reading.range == pytest.approx(2)
    probe.send(forward(2))
    assert probe.spin_until(lambda: probe.collisions)
    collision = probe.collisions[-1]
    assert (collision.x, collision.y, collision.heading, collision.speed) == (1, 1, 4, 2)
    seen = len(probe.ranges)
    probe.send(LEFT)
    assert not probe.spin_until(lambda: len(probe.ranges) > seen, timeout=0.5)
    process.wait_for_output("ignored cmd_vel: the run ended in a collision")
    assert probe.reset().success
    assert probe.spin_until(lambda: len(probe.ranges) > seen)
    assert probe.ranges[-1].range == pytest.approx(6)     # back at the start, facing east
    reading, odom = probe.step(LEFT)
    assert reading.range == pytest.approx(4 * math.sqrt(2)) and yaw(odom) == pytest.approx(math.pi / 4)


@pytest.mark.parametrize("fields, logged", [
    ({"linear_x": float("nan")}, "linear.x=nan is not a finite number"),
    ({"angular_z": float("inf")}, "angular.z=inf is not a finite number"),
    ({"linear_x": 1.0, "angular_z": math.pi / 4}, "holds a turn"),
    ({"linear_x": 4.0}, "linear.x=4.0 is not 1, 2 or 3 cells"),
    ({"linear_x": -1.0}, "linear.x=-1.0 is not 1, 2 or 3 cells"),
    ({"angular_z": math.pi / 2}, "angular.z=1.57"),
    ({"linear_y": 1.0}, "linear.y=1.0 must be 0"),
])
def test_a_bad_cmd_vel_is_rejected_and_the_world_does_not_step(sim, fields, logged):
    probe, process = sim
    before = probe.ranges[-1]
    probe.send(**fields)
    process.wait_for_output(logged)
    assert not probe.spin_until(lambda: probe.latest_step() != message_step(before), timeout=0.3)
    reading, odom = probe.step(LEFT)                # the next valid command is the very next step
    assert message_step(reading) == message_step(before) + 1
    assert reading.range == pytest.approx(4 * math.sqrt(2)) and yaw(odom) == pytest.approx(math.pi / 4)


def test_a_zero_twist_is_a_stop_the_world_does_not_step_and_nothing_is_refused(sim):
    """Nav2 and every teleop send a stop routinely: it used to be logged as a refused command, an ERROR."""
    probe, process = sim
    before = probe.ranges[-1]
    probe.send()
    assert not probe.spin_until(lambda: probe.latest_step() != message_step(before), timeout=0.5)
    reading, odom = probe.step(LEFT)
    assert message_step(reading) == message_step(before) + 1
    assert "rejected" not in process.output() and "ERROR" not in process.output(), process.output()


def test_at_a_fixed_step_rate_only_the_latest_command_of_a_tick_is_applied(ros, tmp_path):
    map_file = tmp_path / "map.txt"
    map_file.write_text(MAP)
    process = NodeProcess("grid_sim", ros, "-p", f"map_file:={map_file}", "-p", "step_rate:=2.0")
    probe = Probe()
    try:
        assert probe.spin_until(lambda: probe.reset_client.service_is_ready(), timeout=15), process.output()
        probe.first_reading(process)
        first = message_step(probe.odoms[-1])
        for command in (LEFT, LEFT, LEFT, RIGHT):    # one burst, well inside one 0.5 s tick
            probe.send(command)
        assert probe.spin_until(lambda: message_step(probe.odoms[-1]) > first, timeout=3)
        stepped, seen = probe.odoms[-1], len(probe.odoms)
        assert yaw(stepped) == pytest.approx(7 * math.pi / 4)   # RIGHT, the latest, from facing east
        # no command, no step: the stream goes on at the rate, the same step again (simulated time stands still)
        assert probe.spin_until(lambda: len(probe.odoms) >= seen + 2, timeout=3)
        assert {message_step(odom) for odom in probe.odoms[seen:]} == {message_step(stepped)}
    finally:
        probe.node.destroy_node()
        assert process.stop() == 0, process.output()


def test_in_lockstep_the_state_is_published_again_while_no_command_comes(sim):
    """A subscriber that matched after a step was published (or lost it: the learner takes readings best
    effort) gets it again after ``repeat_after``; with 0, never."""
    probe, process = sim
    step = probe.latest_step()
    late = Probe()
    assert late.spin_until(lambda: late.latest_step() == step, timeout=3), process.output()
    assert {message_step(reading) for reading in late.ranges} == {step}
    probe.stop_repeats()
    quiet = Probe()
    assert not quiet.spin_until(lambda: quiet.ranges, timeout=1.5)
    late.node.destroy_node()
    quiet.node.destroy_node()


def test_a_step_waits_for_a_subscriber_the_graph_shows_and_gives_up_once_on_one_that_never_matches(sim):
    """The graph shows a subscription before DDS has matched it, so grid_sim holds a step's messages until every
    subscriber it shows has matched. One asking transient local of the volatile range never matches: the step
    waits for it once (2 s), grid_sim says so, and no later step waits for it again."""
    probe, process = sim
    probe.subscribe_unmatchable()
    for _ in range(6):
        probe.step(LEFT)
    warning = "publishing though a subscriber of /range shown in the ROS graph has not matched within 2.0 s"
    process.wait_for_output(warning)
    assert process.output().count(warning) == 1, process.output()


def test_diagnostics_count_the_subscriptions_each_publisher_has_matched_not_the_graph_s(sim):
    """What the stack waits on before it starts the controllers: whether messages reach a subscriber yet, as the
    publisher sees it. The probe's range subscription is matched; one asking transient local of the volatile
    range is in the graph and never matched."""
    from diagnostic_msgs.msg import DiagnosticArray

    from uav_collision_common.diagnostics import matched_in
    probe, process = sim
    matched = {}
    probe.node.create_subscription(DiagnosticArray, "/diagnostics", lambda array: matched.update(
        {status.name: matched_in(status) for status in array.status}), 10)
    assert probe.spin_until(lambda: matched.get("/grid_sim", {}).get("/range") == 1, timeout=10), matched
    assert matched["/grid_sim"]["/odom"] == 1 and matched["/grid_sim"]["/diagnostics"] >= 1
    probe.subscribe_unmatchable()
    assert probe.node.count_subscribers("range") == 2
    assert not probe.spin_until(lambda: matched["/grid_sim"]["/range"] != 1, timeout=3), matched


def test_a_step_held_for_a_subscriber_not_yet_matched_is_sent_when_grid_sim_stops(sim):
    probe, process = sim
    probe.stop_repeats()
    probe.subscribe_unmatchable()
    before = probe.latest_step()
    probe.send(LEFT)
    assert not probe.spin_until(lambda: probe.latest_step() > before, timeout=0.5)      # held for it
    assert process.stop() == 0, process.output()
    assert probe.spin_until(lambda: probe.latest_step() == before + 1, timeout=3), process.output()


def test_repeated_refusals_are_logged_once_per_interval_and_speed_shows_the_world_s_speed(sim):
    probe, process = sim
    for _ in range(20):
        probe.send(linear_x=float("nan"))
    process.wait_for_output("linear.x=nan is not a finite number")
    probe.step(forward(2))                          # a forward move at speed 2 sets the world's speed
    assert sum("linear.x=nan" in line for line in process.lines) == 1      # throttled: one line in 5 s
    parameters = probe.node.create_client(GetParameters, "grid_sim/get_parameters")
    reply = call_service(probe.node, parameters, GetParameters.Request(names=["speed"]))
    assert reply.values[0].integer_value == 2


def test_map_is_a_latched_occupancy_grid(sim):
    probe, _ = sim
    late = Probe()
    assert late.spin_until(lambda: late.maps)
    grid = late.maps[-1]
    assert (grid.info.width, grid.info.height, grid.info.resolution) == (7, 5, 1.0)
    assert [i for i, value in enumerate(grid.data) if value == 100] == [4 * 7 + 2]   # row y = 4, column 2
    late.node.destroy_node()


def test_the_stack_parameters_file_applies_in_any_namespace(ros, tmp_path):
    """config/stack.yaml's keys match a node in any namespace (a plain ``grid_sim:`` key would be ignored)."""
    text = (ROOT / "config" / "stack.yaml").read_text()
    assert "    width: 25\n" in text
    params = tmp_path / "stack.yaml"
    params.write_text(text.replace("    width: 25\n", "    width: 9\n"))
    process = NodeProcess("grid_sim", ros, "--params-file", str(params), "-r", "__ns:=/uav7")
    node = rclpy.create_node("namespace_probe")
    maps = []
    node.create_subscription(OccupancyGrid, "/uav7/map", maps.append, latched_qos(1))
    try:
        assert spin_until(node, lambda: maps, timeout=15), process.output()
        assert maps[-1].info.width == 9
    finally:
        node.destroy_node()
        assert process.stop() == 0, process.output()


def test_install_layout_is_what_ros2_run_expects(ros):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    prefix = get_package_prefix("uav_collision_learning")
    assert EXECUTABLES == __import__("pathlib").Path(prefix) / "lib" / "uav_collision_learning"
    assert os.access(EXECUTABLES / "grid_sim", os.X_OK)
    assert (__import__("pathlib").Path(get_package_share_directory("uav_collision_learning")) / "package.xml").is_file()


@pytest.mark.parametrize("executable, parameters, message", [
    ("grid_sim", ["map_file:={folder}/none.txt"], "cannot read map file"),
    ("grid_sim", ["map_file:={folder}/no_start.txt"], "found 0 start cells 'S', expected exactly one"),
    ("grid_sim", ["map_file:={folder}/ragged.txt"], "row 2 has 2 cells, expected 4 like row 1"),
    ("grid_sim", ["map_file:={folder}/huge.txt"], "3000 rows of up to 3000 cells, more than the 1000 x 1000 cells"),
    ("grid_sim", ["width:=2"], "Parameter width out of range. Min: 3, Max: 1000, value: 2"),
    ("grid_sim", ["height:=-5"], "Parameter height out of range. Min: 3, Max: 1000, value: -5"),
    ("grid_sim", ["obstacle_count:=10000"], "could place only"),
    ("grid_sim", ["max_range:=0"], "Parameter max_range out of range. Min: 1, Max: 1000, value: 0"),
    ("grid_sim", ["sensors:=30"], "sensors: angle 30 must be a multiple of 45 from -180 to 180 degrees"),
    ("grid_sim", ["sensors:=[0, 45, 45]"], "sensors: '45' duplicates '45': one sensor per angle"),
    ("grid_sim", ["dropout:=1.5"], "Parameter dropout out of range Min: 0.0, Max: 1.0, value: 1.5"),
    ("grid_sim", ["spurious:=-0.5"], "Parameter spurious out of range Min: 0.0, Max: 1.0, value: -0.5"),
    ("grid_sim", ["mover_count:=2000"], "mover_count=2000 is more than the 552 free cells"),
    ("grid_sim", ["map_file:={folder}/mover_on_obstacle.txt"], "line 3: the random mover starts on column 2, row 2, "
                                                               "which is an obstacle"),
    ("grid_sim", ["map_file:={folder}/patrol_through_wall.txt"], "line 3: the patrol mover has its path through "
                                                                 "column 2, row 2"),
    ("learner", ["sensors:=45"], "sensors: '45' has no forward sensor; expected one at angle 0"),
    ("learner", ["window_length:=21"], "Parameter window_length out of range. Min: 0, Max: 20, value: 21"),
    ("learner", ["max_range:=0"], "Parameter max_range out of range. Min: 1, Max: 1000, value: 0"),
    ("learner", ["risk:=1.0"], "risk must be a number above 0 and below 1, got 1.0"),
    ("learner", ["batch_size:=0"], "Parameter batch_size out of range. Min: 1"),
    ("random_walk", ["veto_timeout:=-1.0"], "Parameter veto_timeout out of range Min: 0.001, Max: 3600.0, value: -1.0"),
    ("random_walk", ["world_timeout:=0.0"], "Parameter world_timeout out of range Min: 0.001, Max: 3600.0, value: 0.0"),
    *[(node, ["use_sim_time:=false"], "use_sim_time:=false: expected true: the stack has one clock")
      for node in ("grid_sim", "learner", "random_walk", "safety_filter")],
])
def test_a_bad_parameter_stops_the_node_with_a_clear_error(ros, tmp_path, executable, parameters, message):
    (tmp_path / "no_start.txt").write_text("....\n.#..\n")
    (tmp_path / "ragged.txt").write_text("S...\n.#\n")
    (tmp_path / "mover_on_obstacle.txt").write_text("S...\n.#..\nmover random 2 2\n")
    (tmp_path / "patrol_through_wall.txt").write_text("S...\n.#..\nmover patrol 2 1 S 1\n")
    (tmp_path / "huge.txt").write_text("S" + "." * 2999 + ("\n" + "." * 3000) * 2999 + "\n")   # took minutes
    arguments = [a for p in parameters for a in ("-p", p.format(folder=tmp_path))]
    process = NodeProcess(executable, ros, *arguments, "-p", f"checkpoint_dir:={tmp_path}") \
        if executable == "learner" else NodeProcess(executable, ros, *arguments)
    assert process.wait(timeout=30) == 2, process.output()
    assert message in process.output() and "Traceback" not in process.output(), process.output()


def test_every_sensor_has_its_range_topic_and_frame_and_the_movers_are_markers_and_occupancy(ros, tmp_path):
    """Three sensors and a patrol: each sensor's Range along its own ray in its own frame, turned by its angle in
    /tf_static (REP 103: left positive), the mover a cube in map and an occupied cell, all as the core has them."""
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray
    text = MAP + "mover patrol 5 2 S 2\n"
    map_file = tmp_path / "movers.txt"
    map_file.write_text(text)
    process = NodeProcess("grid_sim", ros, "-p", f"map_file:={map_file}", "-p", "sensors:=0,90,-45:5")
    probe = Probe()
    names = ("range", "range_left_90", "range_right_45")
    ranges = {name: [] for name in names}
    for name in names:
        probe.node.create_subscription(Range, name, ranges[name].append, 10)
    markers, occupancy, static = [], [], []
    probe.node.create_subscription(MarkerArray, "movers", markers.append, 10)
    probe.node.create_subscription(OccupancyGrid, "occupancy", occupancy.append, 10)
    probe.node.create_subscription(TFMessage, "/tf_static", static.append, latched_qos(1))
    try:
        assert probe.spin_until(lambda: probe.reset_client.service_is_ready() and static, timeout=15), \
            process.output()
        world = World(parse_map(text), sensors=parse_sensors("0,90,-45:5", 20))
        probe.first_reading(process)
        world.reset()
        for command in (LEFT, LEFT, RIGHT):
            expected = world.step(command.action)
            probe.step(command)
            assert probe.spin_until(lambda: all(ranges[name] and message_step(ranges[name][-1]) ==
                                                message_step(probe.odoms[-1]) for name in names) and
                                    markers and message_step(markers[-1].markers[0]) == message_step(probe.odoms[-1]))
            for name, sensor, cells in zip(names, world.sensors, expected.readings):
                heading = (expected.pose.heading + sensor.turns) % 8
                assert ranges[name][-1].range == pytest.approx(range_metres(cells, heading, 1.0, sensor.max_range))
                assert ranges[name][-1].header.frame_id == "range_sensor" + sensor.suffix
            (x, y), = world.mover_cells
            cube = markers[-1].markers[0]
            assert (cube.pose.position.x, cube.pose.position.y) == (x + 0.5, y + 0.5)
            assert probe.spin_until(lambda: occupancy and occupancy[-1].header.stamp == cube.header.stamp)
            assert occupancy[-1].data[y * 7 + x] == 100 and sum(cell == 100 for cell in occupancy[-1].data) == 2
        frames = {t.child_frame_id: yaw_of(t.transform.rotation) for t in static[-1].transforms}
        assert frames == {"odom": 0.0, "range_sensor": 0.0, "range_sensor_left_90": pytest.approx(math.pi / 2),
                          "range_sensor_right_45": pytest.approx(-math.pi / 4)}
    finally:
        probe.node.destroy_node()
        assert process.stop() == 0, process.output()


def yaw_of(rotation) -> float:
    return 2 * math.atan2(rotation.z, rotation.w)
