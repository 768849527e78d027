"""``random_walk``: the controller. Turns a full round at the start of every run to fill the learner's
window, then picks uniformly among the actions the learner's veto for the current reading allows.

It never moves forward without a veto answer for the current reading: an answer for another step is
stale, and one that does not come within ``veto_timeout`` seconds counts as a veto. A forward move goes
at the speed the veto answered for (the learner keeps the schedule 1 -> 2 -> 3, one run per collision,
so a restarted learner and the controller cannot disagree). It starts the first run itself
(``reset``) once the learner is listening, and again when the simulator stops answering (killed, then
restarted: ``world_timeout``); after a collision it waits, publishing nothing, until the learner has
trained and reset the world (and resets it itself if, the phase over, no reading comes within
``world_timeout``, unless the learner says it has finished).

Vetoes are obeyed only from the node ``learner_node``: while any other node publishes on ``veto``, forward
is forbidden; other publishers on ``collision`` and ``cmd_vel`` are named in a warning. Without DDS
security the graph's node names are all there is to go by (docs/faults.md says what this does not stop).
"""

import sys

import numpy as np
from geometry_msgs.msg import Twist
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from uav_collision_msgs.msg import LearnerStatus
from uav_collision_msgs.srv import Reset

from collision_learner.policy import choose_action
from collision_learner.ros.publisher_watch import PublisherWatch
from uav_grid_sim.motion import HEADING_COUNT, SPEEDS, Action
from uav_grid_sim.ros.node_main import client, declare, publisher, run_node, steady_timer, subscription
from uav_grid_sim.ros.wire import Command, fill_twist, message_step


class RandomWalkNode(Node):
    def __init__(self, cli_args=None):
        """``cli_args``: this node's own ROS arguments, when it shares its process (``composition``)."""
        super().__init__("random_walk", cli_args=cli_args)
        seed = declare(self, "seed", 0, "seed of the walk", low=0, high=2**31 - 1)
        self.cell_size = declare(self, "cell_size", 1.0, "metres per cell, as in grid_sim", low=0.001, high=1000.0)
        self.veto_timeout = declare(self, "veto_timeout", 1.0, (
            "seconds to wait for the veto of a reading before treating it as a veto"), low=0.001, high=3600.0,
            read_only=False)
        self.world_timeout = declare(self, "world_timeout", 5.0, (
            "seconds without a reading after a command or a reset before the simulator counts as gone and a "
            "new run starts (more than a step period of grid_sim's step_rate)"), low=0.001, high=3600.0,
            read_only=False)
        self.rng = np.random.default_rng(seed)
        self.awaiting_reset = False     # after a collision, until the next run's first reading
        self.run_start_step = None      # readings before this step belong to an earlier run
        self.turns_left = 0
        self.current_step = None
        self.latest_step = None         # of any reading, even one that arrived before its run began
        self.acted_step = None
        self.learner_seen = False
        self.vetoes = {}
        self.commands = publisher(self, "cmd_vel")
        subscription(self, "range", self._on_range)
        subscription(self, "veto", self._on_veto)
        subscription(self, "collision", self._on_collision)
        subscription(self, "learner/status", self._on_status)
        self.reset_client = client(self, "reset")
        self._reset_future = None
        self._start_timer = steady_timer(self, 0.1, self._start_when_learner_listens)
        self._timeout_timer = steady_timer(self, self.veto_timeout, self._on_veto_timeout, autostart=False)
        self._world_timer = steady_timer(self, self.world_timeout, self._on_world_silent, autostart=False)
        self.add_on_set_parameters_callback(self._on_parameters)
        self.watch = PublisherWatch(self, also=("collision",))

    def _on_parameters(self, parameters) -> SetParametersResult:
        """The timeouts take effect at once (their ranges are in their descriptors); the others are read-only."""
        for parameter in parameters:
            if parameter.name == "veto_timeout":
                self.veto_timeout = parameter.value
                self._timeout_timer.timer_period_ns = parameter.value * 1e9
            elif parameter.name == "world_timeout":
                self.world_timeout = parameter.value
                self._world_timer.timer_period_ns = parameter.value * 1e9
        return SetParametersResult(successful=True)

    def _on_status(self, status) -> None:
        """After a collision, the learner's phase over and no reading of the next run yet: the reset the learner
        sent may have been lost (a simulator restarted under it), so the world watchdog runs again."""
        self.learner_seen = True
        if not self.awaiting_reset:
            return
        if status.phase == LearnerStatus.PHASE_TRAINING or status.finished:
            self._world_timer.cancel()
        elif self._world_timer.is_canceled():
            self._world_timer.reset()

    def _start_when_learner_listens(self) -> None:
        if not (self.learner_seen and self.watch.obeyed("veto") and self.reset_client.service_is_ready()
                and self.count_subscribers("range") >= 2
                and self.count_subscribers("odom") >= 1):
            return
        self._start_timer.cancel()
        self._world_timer.reset()
        self._reset_future = self.reset_client.call_async(Reset.Request())
        self._reset_future.add_done_callback(self._on_first_reset)

    def _on_world_silent(self) -> None:
        """Nothing came back from a command or a reset: the simulator was killed (a restarted one is at its
        start with a new clock, and a request sent before it came is lost). Start a new run with it."""
        self._world_timer.cancel()
        self._timeout_timer.cancel()
        self.awaiting_reset = False
        self.get_logger().warning(f"no answer from the simulator in {self.world_timeout} s: starting a new run")
        self.run_start_step = self.current_step = self.latest_step = self.acted_step = self._reset_future = None
        self.vetoes.clear()
        self._start_timer.reset()

    def _on_first_reset(self, future) -> None:
        if future is not self._reset_future:
            return           # the answer to a reset given up on
        self._world_timer.cancel()
        self._begin_run(future.result().step)
        if self.latest_step is not None and self.latest_step >= self.run_start_step:
            self.current_step = self.latest_step     # the reset's reading came before the reply
        self._decide()

    def _begin_run(self, first_step: int) -> None:
        self.run_start_step, self.turns_left = first_step, HEADING_COUNT
        self.vetoes = {step: veto for step, veto in self.vetoes.items() if step >= first_step}

    def _on_range(self, reading) -> None:
        step = message_step(reading)
        if step == self.latest_step:
            return           # a simulator at a step rate streams the same step again while nothing moves
        if self.latest_step is not None and step < self.latest_step and self.run_start_step is not None:
            self.get_logger().warning(f"the simulator's clock went back from step {self.latest_step} to {step}: "
                                      f"a restarted simulator, a new run")
            self._begin_run(step)
        self.latest_step = step
        if self.run_start_step is not None and step >= self.run_start_step:
            self._world_timer.cancel()
            self.awaiting_reset = False
            self.current_step = step
            self._decide()

    def _on_veto(self, veto) -> None:
        self.vetoes[veto.step] = veto
        self._decide()

    def _on_collision(self, collision) -> None:
        if self.acted_step is None or collision.step != self.acted_step + 1:
            self.get_logger().warning(f"ignored a collision at step {collision.step}: it follows none of this "
                                      f"controller's commands (the last was for step {self.acted_step})",
                                      throttle_duration_sec=5.0)
            return
        self._world_timer.cancel()            # the learner resets the world once it has trained
        self.awaiting_reset = True
        self._begin_run(collision.step + 1)   # the learner's reset after training starts the next run
        self.current_step = None

    def _decide(self) -> None:
        """Act on the current reading once the learner has answered it (in lockstep, the turn waits too,
        so the learner's window holds every reading of the turn)."""
        step = self.current_step
        if step is None or step == self.acted_step:
            return
        veto = self.vetoes.pop(step, None)
        if veto is None:
            if self._timeout_timer.is_canceled():      # armed while a reading waits for its veto
                self._timeout_timer.reset()
            return
        unusable = not veto.veto and veto.speed not in SPEEDS
        if unusable:
            self.get_logger().warning(f"veto for step {step} allows forward at speed {veto.speed}, not 1, 2 or 3: "
                                      f"not moving forward")
        self._act(veto.veto or unusable or not self.watch.obeyed("veto"), step, veto.speed)

    def _on_veto_timeout(self) -> None:
        self._timeout_timer.cancel()
        if self.current_step is not None and self.current_step != self.acted_step:
            self.get_logger().warning(f"no veto for the reading of step {self.current_step}: not moving forward",
                                      throttle_duration_sec=5.0)
            self._act(True, self.current_step)

    def _act(self, vetoed: bool, step: int, speed: int = None) -> None:
        """``speed``: the one the veto answered for (the learner follows the speed schedule)."""
        if self.turns_left:
            self.turns_left -= 1
            self._send(Command(Action.ROTATE_LEFT), step)
            return
        action = choose_action(vetoed, self.rng)
        self._send(Command(action, speed if action == Action.FORWARD else None), step)

    def _send(self, command: Command, step: int) -> None:
        self._timeout_timer.cancel()
        self._world_timer.reset()
        self.acted_step = step
        self.commands.publish(fill_twist(Twist(), command, self.cell_size))


def main(args=None) -> int:
    return run_node("random_walk", RandomWalkNode, args)


if __name__ == "__main__":
    sys.exit(main())
