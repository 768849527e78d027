"""safety_filter against hostile controllers, as separate processes over DDS: grid_sim, a learner resumed from a
trained checkpoint and the filter, driven by this test through ``cmd_vel_in`` with bursts of forward commands
at every speed, forward at 200 Hz, and a filter whose cell_size does not match the simulator's. Every collision
is traced back to the veto of the reading its move acted on: none may follow a move the model judged."""

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import Twist  # noqa: E402
from sensor_msgs.msg import Range  # noqa: E402
from uav_collision_msgs.msg import CollisionEvent, SafetyFilterState, SafetyVeto  # noqa: E402
from uav_collision_msgs.srv import Reset  # noqa: E402

from collision_learner.core.self_learning import SelfLearner  # noqa: E402
from ros_processes import NodeProcess, call_service, spin_until  # noqa: E402
from uav_grid_sim.grid import generate_map  # noqa: E402
from uav_grid_sim.motion import SPEEDS, Action  # noqa: E402
from uav_grid_sim.wire import Command, fill_twist, message_step  # noqa: E402
from uav_grid_sim.world import World  # noqa: E402

pytestmark = pytest.mark.ros

SECONDS = 12.0
TRAINED_ITERATIONS = 10


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A checkpoint of a learner that walked the default map for TRAINED_ITERATIONS iterations."""
    folder = tmp_path_factory.mktemp("trained")
    learner = SelfLearner(World(generate_map(seed=0)), seed=0)
    while learner.collisions < TRAINED_ITERATIONS * len(SPEEDS):
        learner.learn_next_collision()
    learner.save_checkpoint(folder)
    return folder


class Hostile:
    """A controller that ignores the veto: on each new reading a burst of 1-5 forward commands at random speeds
    (and a turn now and then; a turn too when no reading came for a while, as everything was dropped), or,
    ``rate`` > 0, forward at speed 3 that many times a second."""

    def __init__(self, node, rate: float = 0.0, seed: int = 0):
        self.node, self.rng = node, np.random.default_rng(seed)
        self.commands = node.create_publisher(Twist, "cmd_vel_in", 100)
        self.vetoes, self.collisions, self.states, self.latest = {}, [], [], None
        node.create_subscription(Range, "range", self._on_range, 100)
        node.create_subscription(SafetyVeto, "veto", lambda veto: self.vetoes.__setitem__(veto.step, veto), 1000)
        node.create_subscription(CollisionEvent, "collision", self.collisions.append, 100)
        node.create_subscription(SafetyFilterState, "safety_filter/state", self.states.append, 10_000)
        self.sent = self.quiet = 0
        self.bursting = False          # bursts and the firing start once the learner answers
        node.create_timer(1.0 / rate if rate else 0.1, self._fire if rate else self._unstick)

    def send(self, command: Command) -> None:
        self.commands.publish(fill_twist(Twist(), command, 1.0))      # grid_sim's cells, whatever the filter says
        self.sent += 1

    def _unstick(self) -> None:
        self.quiet += 1
        if self.bursting and self.quiet >= 3:
            self.send(Command(Action.ROTATE_RIGHT))

    def _on_range(self, reading) -> None:
        self.quiet = 0
        step = message_step(reading)
        if step == self.latest or not self.bursting:
            self.latest = step
            return
        self.latest = step
        if self.rng.random() < 0.3:
            self.send(Command(Action.ROTATE_LEFT if self.rng.random() < 0.5 else Action.ROTATE_RIGHT))
        for _ in range(self.rng.integers(1, 6)):
            self.send(Command(Action.FORWARD, int(self.rng.integers(1, 4))))

    def _fire(self) -> None:
        if not self.bursting:        # not before the test hears the vetoes: a collision it cannot judge
            return
        self.send(Command(Action.ROTATE_LEFT) if self.sent % 8 == 7 else Command(Action.FORWARD, 3))

    def judged_collisions(self) -> list:
        """Collisions whose move the model judged safe at its speed (or that no veto judged at all)."""
        wrong = []
        for collision in self.collisions:
            veto = self.vetoes.get(collision.step - 1)
            judged = veto is not None and len(veto.judged_at_speed) == 3 and veto.judged_at_speed[collision.speed - 1]
            if veto is None or judged:
                wrong.append((collision.step, collision.speed, veto))
        return wrong


@pytest.mark.parametrize("mode, filter_arguments", [
    ("bursts", ()),
    ("200 Hz", ()),
    ("bursts", ("-p", "cell_size:=2.0")),
], ids=["bursts of 1-5 at every speed", "forward at 200 Hz", "a filter told 2-m cells"])
def test_no_collision_follows_a_move_the_model_judged_whatever_the_controller_sends(domain_node, tmp_path, trained,
                                                                                   mode, filter_arguments):
    environment, node = domain_node
    hostile = Hostile(node, rate=200.0 if mode == "200 Hz" else 0.0)
    sim = NodeProcess("grid_sim", environment)
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={trained}")
    safety = NodeProcess("safety_filter", environment, *filter_arguments)
    try:
        learner.wait_for_output("resumed from", timeout=30)
        assert spin_until(node, lambda: node.count_subscribers("cmd_vel_in") and node.count_publishers("veto"),
                          timeout=30), safety.output()
        reset = node.create_client(Reset, "reset")

        def filter_passed() -> bool:
            return any(state.action == SafetyFilterState.PASSED for state in hostile.states)

        # turns until the filter passes one and the learner answers (it answers no step 0). The filter passes a
        # turn only on a reading it got, and in lockstep the world publishes one only when it steps or resets:
        # a filter matched after the learner's reset waits for good, so the world is reset now and then
        for attempt in range(50):
            hostile.send(Command(Action.ROTATE_LEFT))
            if spin_until(node, lambda: hostile.vetoes and filter_passed(), timeout=0.5):
                break
            if attempt % 5 == 4:
                call_service(node, reset, Reset.Request())
        assert hostile.vetoes and filter_passed(), safety.output() + learner.output()
        hostile.bursting = True
        if mode == "bursts":
            hostile.send(Command(Action.ROTATE_LEFT))      # every reading after it gets a burst
        spin_until(node, lambda: False, timeout=SECONDS)
        passed_per_step = {}
        for state in hostile.states:
            if state.action == SafetyFilterState.PASSED:
                passed_per_step[state.step] = passed_per_step.get(state.step, 0) + 1
        moved = sum(passed_per_step.values())
        assert moved > 50, safety.output()                               # the UAV moved: the test tested
        assert hostile.sent > 2 * moved                                  # most commands were never judged
        assert max(passed_per_step.values()) == 1, "a command passed without a fresh judgement"
        assert not hostile.judged_collisions(), hostile.judged_collisions()
        if filter_arguments:
            safety.wait_for_output("cell_size is 2.0 m but grid_sim's map has cells of 1.0 m: using the map's")
    finally:
        for process in (safety, learner, sim):
            assert process.stop() == 0, process.output()
