"""Faults over real DDS: lost and duplicated readings, and nodes killed with SIGKILL and restarted."""

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import Range  # noqa: E402
from uav_collision_msgs.msg import CollisionEvent, LearnerStatus, SafetyVeto  # noqa: E402
from uav_collision_msgs.srv import Reset  # noqa: E402

from collision_learner.core.checkpoint import read_checkpoint  # noqa: E402
from collision_learner.core.events import true_labels  # noqa: E402
from ros_processes import NodeProcess, assert_nothing_lost, odometry, range_reading, spin_until  # noqa: E402
from uav_collision_common.duplicates import CHECK_SECONDS, NEWCOMER_SECONDS, PERSIST_SECONDS  # noqa: E402
from uav_collision_common.endpoints import latched_qos, sensor_qos  # noqa: E402
from uav_grid_sim.grid import generate_map  # noqa: E402
from uav_grid_sim.motion import Action, Pose  # noqa: E402
from uav_grid_sim.wire import message_step  # noqa: E402
from uav_grid_sim.world import World  # noqa: E402

pytestmark = pytest.mark.ros

WINDOW = 3


def windows_of(runs: list) -> set:
    """Every event a learner may store from these runs: ``WINDOW`` readings of consecutive steps of one run,
    none of them lost, with the speed the learner answered the last one for; a window that starts over (a run's
    first step, the step after a lost one) is filled with that step's reading, as a UAV that hovered there.
    ``runs``: per run, a list of (reading or None if lost, speed answered or None)."""
    events = set()
    for run in runs:
        for end in range(len(run)):
            start = end
            while start > 0 and end - start < WINDOW - 1 and run[start - 1][0] is not None:
                start -= 1
            window = [reading for reading, _ in run[start:end + 1]]
            if None not in window and run[end][1] is not None:
                events.add((*([window[0]] * (WINDOW - len(window)) + window), run[end][1]))
    return events


def test_lost_and_duplicated_readings_are_never_glued_into_an_event_or_mislabelled(tmp_path, domain_node):
    """A stand-in simulator walks the core world at random and publishes best effort (as a sensor driver
    would), losing 10% of the readings and sending 5% of the steps twice."""
    environment, node = domain_node
    folder = tmp_path / "checkpoint"
    ranges = node.create_publisher(Range, "range", sensor_qos(10))
    odoms = node.create_publisher(Odometry, "odom", sensor_qos(10))
    collisions = node.create_publisher(CollisionEvent, "collision", 10)
    answers, statuses = {}, []
    node.create_subscription(SafetyVeto, "veto", lambda v: answers.__setitem__(v.step, v), 100)
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 10)
    world, rng = World(generate_map(seed=0)), np.random.default_rng(3)
    clock = {"step": 0}
    runs = [[]]

    def on_reset(request, response):
        world.reset()
        clock["step"] += 1
        runs.append([])
        response.success, response.step = True, clock["step"]
        return response

    node.create_service(Reset, "reset", on_reset)
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={folder}")

    def publish_step():
        step, lost = clock["step"], rng.random() < 0.10
        reading = range_reading(world.reading, world.pose.heading, step)
        odom = odometry(world.pose, reading.header.stamp)
        for _ in range(2 if rng.random() < 0.05 else 1):
            if not lost:
                ranges.publish(reading)
            odoms.publish(odom)
        answered = not lost and spin_until(node, lambda: step in answers, timeout=5.0)
        runs[-1].append((None if lost else world.reading, answers[step].speed if answered else None))

    try:
        assert spin_until(node, lambda: statuses and node.count_subscribers("range") >= 1), learner.output()
        speed, steps = 1, 0
        while not (statuses[-1].collisions >= 4 and statuses[-1].phase == LearnerStatus.PHASE_GATHERING):
            assert steps < 4000, "the learner did not learn 4 collisions in 4,000 steps:\n" + learner.output()
            publish_step()
            speed = runs[-1][-1][1] or speed
            action = Action(rng.choice([Action.ROTATE_LEFT, Action.ROTATE_RIGHT, Action.FORWARD, Action.FORWARD]))
            if action == Action.FORWARD:
                world.set_speed(speed)
            result = world.step(action)
            clock["step"] += 1
            steps += 1
            if result.collided:
                collisions.publish(CollisionEvent(step=clock["step"], x=result.pose.x, y=result.pose.y,
                                                  heading=result.pose.heading, speed=speed))
                assert spin_until(node, lambda: not world.crashed, timeout=30.0), learner.output()   # trained, reset
        saved = read_checkpoint(folder)
        events, labels = saved["events"], saved["labels"]
        assert labels.sum() >= 1 and len(labels) >= 20
        assert np.array_equal(labels, true_labels(events))                # no mislabelled event
        possible = windows_of(runs)
        glued = [event for event in map(tuple, events.tolist()) if event not in possible]
        assert not glued, f"events of readings that never came one after the other: {glued}"
        assert sum(reading is None for run in runs for reading, _ in run) >= 0.05 * steps
    finally:
        learner.stop()


def test_the_stack_goes_on_after_the_controller_and_the_simulator_are_killed_and_restarted(tmp_path, domain_node):
    """A restarted node starts a new run with a reset: the controller then turns a full round, so no event
    could span the restart even if the learner glued readings (it does not, test above: a reset or a new
    simulator clock is a step that does not follow). Every node runs on simulated time, which stands still
    while the world waits: the watchdogs and the learner's reset retries must not hang on it."""
    environment, node = domain_node
    folder = tmp_path / "checkpoint"
    statuses, commands = [], []
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 50)
    node.create_subscription(Twist, "cmd_vel", commands.append, 1000)
    sim_time = ("-p", "use_sim_time:=true")
    walker_arguments = ("-p", "world_timeout:=2.0", *sim_time)
    sim = NodeProcess("grid_sim", environment, *sim_time)
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={folder}", *sim_time)
    walker = NodeProcess("random_walk", environment, *walker_arguments)

    def learnt_two_more(moves=200):
        """Two more collisions learnt, then ``moves`` commands into the next run (gathering)."""
        target = statuses[-1].collisions + 2
        assert spin_until(node, lambda: statuses[-1].collisions >= target
                          and statuses[-1].phase == LearnerStatus.PHASE_GATHERING), \
            "\n".join([f"the learner's last status: {statuses[-1]}", sim.output(), learner.output(), walker.output()])
        sent = len(commands)
        assert spin_until(node, lambda: len(commands) >= sent + moves or statuses[-1].collisions > target)

    try:
        assert spin_until(node, lambda: statuses), learner.output()
        learnt_two_more()
        walker.process.kill()
        walker.process.wait()
        before = read_checkpoint(folder)
        spin_until(node, lambda: False, timeout=0.5)           # the commands still on their way
        sent = len(commands)
        spin_until(node, lambda: False, timeout=1.0)
        assert len(commands) == sent                     # nobody else moves the UAV
        walker = NodeProcess("random_walk", environment, *walker_arguments)
        learnt_two_more()
        sent = len(commands)
        spin_until(node, lambda: len(commands) > sent)       # mid-run: the command just sent gets no reading
        sim.process.kill()
        sim.process.wait()
        sim = NodeProcess("grid_sim", environment, *sim_time)
        learnt_two_more()
        # killed while the learner trains: its reset after the phase is lost, and asked again of the new one
        assert spin_until(node, lambda: statuses[-1].phase == LearnerStatus.PHASE_TRAINING)
        sim.process.kill()
        sim.process.wait()
        sim = NodeProcess("grid_sim", environment, *sim_time)
        learnt_two_more()
        # the controller notices either way: the command got no reading, or (when the simulator died while
        # the learner trained) the reset after training came from a clock that started over
        assert "no answer from the simulator" in walker.output() or "clock went back" in walker.output()
        after = read_checkpoint(folder)
        assert_nothing_lost(before, after)
        assert np.array_equal(after["labels"], true_labels(after["events"]))
    finally:
        for process in (walker, learner, sim):
            process.stop()


def test_a_fake_collision_from_a_second_publisher_stalls_nothing(domain_node, three_nodes):
    """One stray CollisionEvent (another node on the topic) used to stop the controller for good."""
    environment, node = domain_node
    statuses = []
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 50)
    fakes = node.create_publisher(CollisionEvent, "collision", 10)
    nodes = three_nodes()
    learner, walker = nodes.learner, nodes.walker
    try:
        assert spin_until(node, lambda: statuses and statuses[-1].collisions >= 1), learner.output()
        def received_by_both() -> bool:
            return all("ignored a collision at step 1000000000" in process.output() for process in (walker, learner))

        for _ in range(10):          # again until both got one: once, under load, the first ones never arrived
            fakes.publish(CollisionEvent(step=10**9, x=0, y=0, heading=0, speed=1))
            if spin_until(node, received_by_both, timeout=1.0):
                break
        assert received_by_both(), walker.output() + learner.output()
        learnt = statuses[-1].collisions
        assert spin_until(node, lambda: statuses[-1].collisions >= learnt + 2, timeout=60), walker.output()
        learner.wait_for_output("ignored a collision at step 1000000000 that does not fit what the learner saw")
    finally:
        assert nodes.stop() == [0, 0, 0], walker.output() + learner.output()


def is_forward(command) -> bool:
    return command.linear.x > 0


def test_vetoes_are_obeyed_only_from_the_learner_and_other_publishers_are_named(domain_node, three_nodes):
    """A second node answering every reading with "forward is safe" used to be obeyed."""
    environment, node = domain_node
    statuses, commands = [], []
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 50)
    node.create_subscription(Twist, "cmd_vel", commands.append, 1000)
    nodes = three_nodes()
    learner, walker = nodes.learner, nodes.walker
    try:
        assert spin_until(node, lambda: sum(map(is_forward, commands)) >= 5), walker.output()
        fake_vetoes = node.create_publisher(SafetyVeto, "veto", 10)
        strangers = [node.create_publisher(CollisionEvent, "collision", 10),
                     node.create_publisher(Twist, "cmd_vel", 10)]

        def allow_forward(reading):
            fake_vetoes.publish(SafetyVeto(header=reading.header, step=message_step(reading), veto=False, speed=1))
        fake_answers = node.create_subscription(Range, "range", allow_forward, sensor_qos(10))
        for topic in ("veto", "collision", "cmd_vel"):
            walker.wait_for_output(f"/test_probe now publishing on {topic}")
        sent = len(commands)
        assert spin_until(node, lambda: len(commands) >= sent + 150), walker.output()
        assert not any(map(is_forward, commands[sent:])), "forward moves while a stranger published vetoes"
        for entity in (fake_answers, fake_vetoes, *strangers):
            node.destroy_subscription(entity) if entity is fake_answers else node.destroy_publisher(entity)
        walker.wait_for_output("only the expected nodes publish on veto again")
        sent = len(commands)
        assert spin_until(node, lambda: sum(map(is_forward, commands[sent:])) >= 5), walker.output()
    finally:
        assert nodes.stop() == [0, 0, 0], walker.output() + learner.output()


def play_the_learner(node, status: LearnerStatus = None) -> list:
    """This test's node plays the learner: it answers every reading with forward allowed, never resets, and
    publishes ``status`` (by default: gathering) as it is then, five times a second. The commands it receives,
    in a list."""
    commands = []
    node.create_subscription(Twist, "cmd_vel", commands.append, 1000)
    node.create_subscription(Odometry, "odom", lambda odom: None, sensor_qos(10))
    vetoes = node.create_publisher(SafetyVeto, "veto", 10)
    node.create_subscription(Range, "range", lambda reading: vetoes.publish(
        SafetyVeto(header=reading.header, step=message_step(reading), veto=False, speed=1)), sensor_qos(10))
    status_publisher = node.create_publisher(LearnerStatus, "learner/status", 10)
    status = status or LearnerStatus(phase=LearnerStatus.PHASE_GATHERING)
    node.create_timer(0.2, lambda: status_publisher.publish(status))
    return commands


def test_a_reset_that_never_comes_after_a_collision_is_given_by_the_controller_unless_the_learner_finished(
        domain_node):
    """The learner's reset after its phase can be lost (a simulator restarted under it): the controller used to
    wait for it for ever. This test plays the learner: it allows every forward move and never resets."""
    environment, node = domain_node
    status = LearnerStatus(phase=LearnerStatus.PHASE_GATHERING, finished=True)
    commands, collisions = play_the_learner(node, status), []
    node.create_subscription(CollisionEvent, "collision", collisions.append, 10)
    sim = NodeProcess("grid_sim", environment)
    walker = NodeProcess("random_walk", environment, "-p", "learner_node:=/test_probe", "-p", "world_timeout:=1.0")
    try:
        assert spin_until(node, lambda: collisions, timeout=30), walker.output()
        spin_until(node, lambda: False, timeout=3.0)
        sent = len(commands)
        spin_until(node, lambda: False, timeout=3.0)
        assert len(commands) == sent, "the controller moved on after the learner said it had finished"
        status.finished = False
        assert spin_until(node, lambda: len(commands) > sent + 10), walker.output()
        assert "no answer from the simulator in 1.0 s: starting a new run" in walker.output()
    finally:
        for process in (walker, sim):
            assert process.stop() == 0, process.output()


def test_commands_wait_for_a_subscriber_the_graph_shows_and_give_up_once_on_one_that_never_matches(domain_node):
    """A lockstep run can be over in a second, before DDS has matched a recorder the graph already shows (a CI
    run's bag had no cmd_vel at all), so the controller holds its commands until every subscriber it shows has
    matched. One asking transient local of the volatile cmd_vel never matches: the walk waits for it once (2 s),
    says so, and goes on."""
    environment, node = domain_node
    commands = play_the_learner(node)
    node.create_subscription(Twist, "cmd_vel", lambda command: None, latched_qos(1))
    sim = NodeProcess("grid_sim", environment)
    walker = NodeProcess("random_walk", environment, "-p", "learner_node:=/test_probe")
    warning = "publishing though a subscriber of /cmd_vel shown in the ROS graph has not matched within 2.0 s"
    try:
        assert spin_until(node, lambda: warning in walker.output(), timeout=30), walker.output()
        assert spin_until(node, lambda: len(commands) > 20, timeout=30), walker.output()
        assert walker.output().count(warning) == 1, walker.output()
    finally:
        for process in (walker, sim):
            assert process.stop() == 0, process.output()


def test_the_first_run_waits_until_cmd_vel_has_matched_command_listeners_subscriptions(domain_node):
    """The stack counts the subscribers it started (the simulator and the recorder) into ``command_listeners``:
    a recorder the controller has not discovered yet is not in its graph, so the outbox alone would not wait
    for it. With 3 asked and 2 there (the simulator and this test), no command goes until a third comes."""
    environment, node = domain_node
    commands = play_the_learner(node)
    sim = NodeProcess("grid_sim", environment)
    walker = NodeProcess("random_walk", environment, "-p", "learner_node:=/test_probe", "-p", "command_listeners:=3")
    try:
        assert spin_until(node, lambda: "cmd_vel matched by 3 subscribers" in walker.output(), timeout=30), \
            walker.output()
        assert not commands, walker.output()
        third = []
        node.create_subscription(Twist, "cmd_vel", third.append, 1000)
        assert spin_until(node, lambda: len(third) > 20, timeout=30), walker.output()
    finally:
        for process in (walker, sim):
            assert process.stop() == 0, process.output()


def test_with_use_stamped_the_commands_are_twist_stamped_end_to_end(domain_node, three_nodes):
    """ros2_control's diff_drive_controller takes only TwistStamped in Jazzy, and Nav2 is moving to it."""
    from geometry_msgs.msg import TwistStamped
    environment, node = domain_node
    statuses, commands = [], []
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 50)
    node.create_subscription(TwistStamped, "cmd_vel", commands.append, 1000)
    stamped = ("-p", "use_stamped:=true")
    nodes = three_nodes(sim=stamped, walker=stamped)
    assert spin_until(node, lambda: statuses and statuses[-1].collisions >= 2, timeout=60), nodes.learner.output()
    # the walk goes on after them; this probe may have been discovered only after the first collisions (~0.1 s in)
    assert spin_until(node, lambda: len(commands) > 20, timeout=30), nodes.walker.output()
    stamps = [c.header.stamp.sec + c.header.stamp.nanosec * 1e-9 for c in commands]
    assert max(stamps) > 0 and max(stamps) < 1e9, "stamped, on the simulated clock (step k is k * 0.1 s)"
    assert nodes.stop() == [0, 0, 0]


def test_a_use_stamped_set_on_one_side_only_is_named_as_such(domain_node, three_nodes):
    """grid_sim takes TwistStamped, random_walk sends Twist: DDS never matches them, and the walker says why."""
    nodes = three_nodes(sim=("-p", "use_stamped:=true"))
    nodes.walker.wait_for_output("a subscriber of /cmd_vel takes geometry_msgs/msg/TwistStamped where this node "
                                 "publishes geometry_msgs/msg/Twist: set use_stamped alike on both sides", timeout=60)
    assert nodes.stop() == [0, 0, 0]


def test_every_node_reports_its_state_on_diagnostics(domain_node, three_nodes):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    environment, node = domain_node
    latest = {}
    node.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda array: latest.update({status.name: status for status in array.status}), 100)
    nodes = three_nodes()
    safety = NodeProcess("safety_filter", environment)
    try:
        def learnt() -> bool:
            """Each node reports once a second: grid_sim's report of the second collision may come after the
            learner's."""
            if not {"/grid_sim", "/learner", "/random_walk", "/safety_filter"} <= set(latest):
                return False
            values = {name: {v.key: v.value for v in latest[name].values} for name in ("/grid_sim", "/learner")}
            return values["/learner"]["collisions learnt"] not in ("0", "1") \
                and int(values["/grid_sim"]["collisions"]) >= 2 and latest["/safety_filter"].message == "filtering"

        assert spin_until(node, learnt, timeout=60), latest
        values = {name: {v.key: v.value for v in status.values} for name, status in latest.items()}
        assert {"/grid_sim", "/learner", "/random_walk", "/safety_filter"} <= set(latest)
        assert int(values["/grid_sim"]["collisions"]) >= 2 and values["/grid_sim"]["step_rate"] == "lockstep"
        assert values["/learner"]["phase"] in ("training", "gathering") and "accuracy" in values["/learner"]
        assert values["/random_walk"]["vetoes obeyed"] == "True"
        assert latest["/safety_filter"].message == "filtering" and int(values["/safety_filter"]["latest reading"]) >= 0
        nodes.sim.stop()               # no more readings: the filter's goes stale, and it says so
        assert spin_until(node, lambda: "stale" in latest["/safety_filter"].message, timeout=10), latest
        assert latest["/safety_filter"].level == DiagnosticStatus.WARN
    finally:
        codes = [safety.stop(), *nodes.stop()]       # every one, whatever the first says
    assert codes == [0, 0, 0, 0]


def test_a_second_node_of_the_same_name_refuses_to_start_and_the_first_says_so(tmp_path, domain_node):
    """A second learner on the domain silently stalled learning: 44 collisions learnt per 10 s fell to 0."""
    environment, node = domain_node
    first = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path / 'one'}")
    second = None
    try:
        assert spin_until(node, lambda: ("learner", "/") in node.get_node_names_and_namespaces(), timeout=20)
        spin_until(node, lambda: False, timeout=NEWCOMER_SECONDS + 0.5)     # the first is past its start-up check
        impostor = rclpy.create_node("learner")               # one that stays: the first says so
        first.wait_for_output("a second node named /learner is on ROS domain", timeout=10)
        impostor.destroy_node()
        second = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path / 'two'}")
        assert second.wait(timeout=30) == 2, second.output()
        assert "another node named /learner is already on ROS domain" in second.output(), second.output()
        assert "Traceback" not in second.output()
        assert first.process.poll() is None
    finally:
        codes = [first.stop(), second.stop() if second is not None else 2]     # the second: refused already
    assert codes == [0, 2], first.output()


def test_a_young_node_goes_on_when_a_duplicate_appears_only_for_a_moment(tmp_path, domain_node):
    """A second learner that its name's claim refused is in the graph for a moment as it exits: a first learner
    still young (under NEWCOMER_SECONDS) took itself for the newcomer and refused, under load in CI."""
    environment, node = domain_node
    first = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path}")
    try:
        assert spin_until(node, lambda: ("learner", "/") in node.get_node_names_and_namespaces(), timeout=20)
        passing = rclpy.create_node("learner")       # seen by at least one of the first's checks, a second apart
        spin_until(node, lambda: False, timeout=CHECK_SECONDS + 0.2)
        passing.destroy_node()
        spin_until(node, lambda: False, timeout=PERSIST_SECONDS + CHECK_SECONDS)
        assert first.process.poll() is None, first.output()
        assert "another node named" not in first.output() and "a second node named" not in first.output()
    finally:
        code = first.stop()
    assert code == 0, first.output()


def test_a_second_simulator_and_learner_on_one_host_refuse_before_they_do_anything(tmp_path, domain_node, three_nodes):
    """A second learner learnt 3-10 collisions and wrote its own checkpoint before the graph showed it the first; a
    second grid_sim stepped the world on the live controller's commands for ~1.7 s. On one host each knows at
    once: no publisher of theirs ever appears, and no checkpoint is written."""
    environment, node = domain_node
    nodes = three_nodes()
    assert spin_until(node, lambda: node.count_publishers("veto") == 1 and node.count_publishers("cmd_vel") == 1,
                      timeout=20), nodes.learner.output()
    most = {"range": 0, "veto": 0, "cmd_vel": 0}
    for executable, arguments in (("grid_sim", ()), ("learner", ("-p", f"checkpoint_dir:={tmp_path / 'two'}"))):
        second = NodeProcess(executable, environment, *arguments)
        while second.process.poll() is None:
            spin_until(node, lambda: False, timeout=0.02)
            for topic in most:
                most[topic] = max(most[topic], node.count_publishers(topic))
        assert second.wait(timeout=10) == 2, second.output()
        lines = [line for line in second.output().splitlines() if line.strip()]
        assert lines == [f"{executable}: another node named /{executable} is already on ROS domain "
                         f"{environment['ROS_DOMAIN_ID']} (on this host): not starting a second one (give this one "
                         f"another name, -r __node:=NAME, or another domain)"], second.output()
    assert most == {"range": 1, "veto": 1, "cmd_vel": 1}, most
    assert not (tmp_path / "two").exists()
    assert nodes.stop() == [0, 0, 0]


def test_a_second_simulator_publishing_readings_is_named_by_the_learner(tmp_path, domain_node):
    environment, node = domain_node
    sim = NodeProcess("grid_sim", environment)
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path}")
    try:
        node.create_publisher(Range, "range", 10)             # this test's node as a second simulator
        learner.wait_for_output("2 nodes publish /range: /grid_sim, /test_probe", timeout=20)
    finally:
        codes = [learner.stop(), sim.stop()]         # both, whatever the first says
    assert codes == [0, 0], learner.output() + sim.output()


def test_a_veto_lost_on_its_way_is_sent_again_when_the_simulator_repeats_its_step(tmp_path, domain_node):
    """grid_sim in lockstep publishes a step again after ``repeat_after`` without a command: the learner answers
    the repeat of a step it has answered, so a controller whose veto was lost (it matched the learner late) is
    not left waiting."""
    environment, node = domain_node
    ranges = node.create_publisher(Range, "range", sensor_qos(10))
    odoms = node.create_publisher(Odometry, "odom", sensor_qos(10))
    first, statuses = [], []
    early = node.create_subscription(SafetyVeto, "veto", first.append, 10)
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 10)
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path}")

    def publish_step_1():
        reading = range_reading(5, 0, 1)
        ranges.publish(reading)
        odoms.publish(odometry(Pose(12, 12, 0), reading.header.stamp))

    try:
        assert spin_until(node, lambda: statuses and node.count_subscribers("odom") >= 1 and
                          early.get_publisher_count() >= 1), learner.output()
        publish_step_1()
        assert spin_until(node, lambda: first, timeout=10), learner.output()
        node.destroy_subscription(early)                     # the answer is gone: a controller that missed it
        late = []
        subscription = node.create_subscription(SafetyVeto, "veto", late.append, 10)
        assert spin_until(node, lambda: subscription.get_publisher_count() >= 1), learner.output()
        assert not spin_until(node, lambda: late, timeout=0.5)
        publish_step_1()                                     # the repeat
        assert spin_until(node, lambda: late, timeout=10), learner.output()
        assert (late[0].step, late[0].veto, late[0].judged) == (first[0].step, first[0].veto, first[0].judged)
        assert late[0].step == 1
    finally:
        learner.stop()


def test_a_controller_left_waiting_says_what_for(domain_node):
    environment, _ = domain_node
    walker = NodeProcess("random_walk", environment)
    try:
        walker.wait_for_output("waiting for the learner's status, vetoes from the learner alone, the simulator's "
                               "reset service, cmd_vel matched by 1 subscriber", timeout=20)
    finally:
        assert walker.stop() == 0, walker.output()
