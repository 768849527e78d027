"""``random_walk``: the controller, a ``controller.WalkController`` behind ROS topics. It turns a full round at
the start of every run to fill the learner's window, then picks uniformly among the actions the learner's veto
for the current reading allows, never moving forward without a fresh veto (``veto_timeout``). It starts the
first run itself (``reset``) once the learner is listening, and again when the simulator stops answering
(killed, then restarted: ``world_timeout``); after a collision it waits, publishing nothing, until the learner
has trained and reset the world (and resets it itself if, the phase over, no reading comes within
``world_timeout``, unless the learner says it has finished).

Vetoes are obeyed only from the node ``learner_node``: while any other node publishes on ``veto``, forward
is forbidden; other publishers on ``collision`` and ``cmd_vel`` are named in a warning. Without DDS
security the graph's node names are all there is to go by (docs/faults.md says what this does not stop).
"""

import math
import sys
import time

import numpy as np
from rclpy.node import Node
from uav_collision_msgs.msg import LearnerStatus
from uav_collision_msgs.srv import Reset

from collision_learner.core.controller import CALL_RESET, WAIT_FOR_LEARNER, Send, Timer, WalkController, Warn
from collision_learner.ros.commands import command_message
from collision_learner.ros.publisher_watch import PublisherWatch
from uav_collision_common.duplicates import claim_name
from uav_collision_common.diagnostics import OK, WARN, report_diagnostics
from uav_collision_common.endpoints import client, publisher, steady_timer, subscription
from uav_collision_common.matching import MatchedOutbox, other_types
from uav_collision_common.node_runner import run_node
from uav_collision_common.parameters import declare, on_change
from uav_grid_sim.settings import Setting
from uav_grid_sim.wire import CELL_SIZE, USE_STAMPED, message_step

THROTTLE_SECONDS = 5.0
SEED = Setting("seed", 0, "seed of the walk", low=0, high=2**31 - 1)
VETO_TIMEOUT = Setting("veto_timeout", 1.0, "seconds to wait for the veto of a reading before treating it as a veto",
                       low=0.001, high=3600.0, runtime=True)
WORLD_TIMEOUT = Setting("world_timeout", 5.0, "seconds without a reading after a command or a reset before the "
                        "simulator counts as gone and a new run starts (more than a step period of grid_sim's "
                        "step_rate)", low=0.001, high=3600.0, runtime=True)
COMMAND_LISTENERS = Setting("command_listeners", 1, "subscriptions cmd_vel must have matched before the first run: "
                            "the simulator's, and a recorder's where one runs (the stack counts them)", low=1,
                            high=1000)


class RandomWalkNode(Node):
    def __init__(self, cli_args=None):
        """``cli_args``: this node's own ROS arguments, when it shares its process (``composition``)."""
        super().__init__("random_walk", cli_args=cli_args)
        claim_name(self)          # before any endpoint: a second one does nothing
        seed = declare(self, SEED)
        self.cell_size, self.stamped = declare(self, CELL_SIZE), declare(self, USE_STAMPED)
        self.veto_timeout, self.world_timeout = declare(self, VETO_TIMEOUT), declare(self, WORLD_TIMEOUT)
        self.command_listeners = declare(self, COMMAND_LISTENERS)
        self.learner_seen = False
        self._warned = {}               # when each kind of throttled warning was last logged
        self.commands = publisher(self, "cmd_vel", stamped=self.stamped)
        # a whole lockstep run can take under a second: a recorder matched late would miss all of it
        self.outbox = MatchedOutbox(self, [self.commands])
        subscription(self, "range", lambda reading: self._do(self.control.reading(message_step(reading))))
        subscription(self, "veto", lambda veto: self._do(self.control.veto(veto)))
        subscription(self, "collision", lambda collision: self._do(self.control.collision(collision.step)))
        subscription(self, "learner/status", self._on_status)
        self.reset_client = client(self, "reset")
        self._reset_future = None
        self._watchdogs = {"veto": steady_timer(self, self.veto_timeout, self._on_veto_timeout, autostart=False),
                        "world": steady_timer(self, self.world_timeout, self._on_world_silent, autostart=False)}
        self._start_timer = steady_timer(self, 0.1, self._start_when_learner_listens)
        self._waiting_since = time.monotonic()      # for the learner: said after THROTTLE_SECONDS
        on_change(self, {VETO_TIMEOUT: self._set_veto_timeout, WORLD_TIMEOUT: self._set_world_timeout})
        self.watch = PublisherWatch(self, also=("collision",))
        self.control = WalkController(np.random.default_rng(seed), lambda: self.watch.obeyed("veto"))
        report_diagnostics(self, self._diagnostics)

    def _diagnostics(self) -> tuple:
        control = self.control
        values = {"acted on step": control.acted_step, "turns left": control.turns_left,
                  "waiting for the learner's reset": control.awaiting_reset, "vetoes obeyed": self.watch.obeyed("veto")}
        if not values["vetoes obeyed"]:
            return WARN, f"forward forbidden: vetoes do not come from {self.watch.learner} alone", values
        return OK, "waiting for the learner's reset" if control.awaiting_reset else "walking", values

    def _set_veto_timeout(self, seconds: float) -> None:
        self.veto_timeout = seconds
        self._watchdogs["veto"].timer_period_ns = seconds * 1e9

    def _set_world_timeout(self, seconds: float) -> None:
        self.world_timeout = seconds
        self._watchdogs["world"].timer_period_ns = seconds * 1e9

    def _do(self, effects: list) -> None:
        """Carries out what the controller decided."""
        for effect in effects:
            if isinstance(effect, Send):
                self.outbox.send([(self.commands, command_message(self, self.commands, effect.command,
                                                                  self.cell_size, self.stamped))])
            elif isinstance(effect, Timer):
                (self._watchdogs[effect.name].reset if effect.on else self._watchdogs[effect.name].cancel)()
            elif isinstance(effect, Warn):
                self._warn(effect)
            elif effect == CALL_RESET:
                self._reset_future = future = self.reset_client.call_async(Reset.Request())
                future.add_done_callback(self._on_reset_answer)
            elif effect == WAIT_FOR_LEARNER:
                self._reset_future = None
                self._waiting_since = time.monotonic()
                self._start_timer.reset()

    def _warn(self, warning: Warn) -> None:
        """A throttled warning once per THROTTLE_SECONDS for each kind: rclpy's own throttle belongs to one call
        site, and every warning of the controller is logged from here."""
        if warning.throttled:
            now = time.monotonic()
            if now - self._warned.get(warning.kind, -math.inf) < THROTTLE_SECONDS:
                return
            self._warned[warning.kind] = now
        self.get_logger().warning(warning.text)

    def _on_status(self, status) -> None:
        self.learner_seen = True
        self._do(self.control.learner_status(status.phase == LearnerStatus.PHASE_TRAINING or status.finished))

    def _start_when_learner_listens(self) -> None:
        """``cmd_vel`` matched by ``command_listeners`` subscribers (not only shown in the graph), so the run's
        first command reaches the simulator and a recorder this node has not discovered yet; the outbox holds
        commands while any other subscriber the graph shows has not matched."""
        missing = [what for what, ready in (
            ("the learner's status", self.learner_seen), ("vetoes from the learner alone", self.watch.obeyed("veto")),
            ("the simulator's reset service", self.reset_client.service_is_ready()),
            (f"cmd_vel matched by {self.command_listeners} subscriber{'s' * (self.command_listeners > 1)}",
             self.commands.get_subscription_count() >= self.command_listeners),
            ("the learner on range", self.count_subscribers("range") >= 2),
            ("the learner on odom", self.count_subscribers("odom") >= 1)) if not ready]
        if missing:
            mismatch = other_types(self, self.commands)
            if mismatch:
                self.get_logger().warning(f"waiting for cmd_vel's subscribers: {mismatch}",
                                          throttle_duration_sec=THROTTLE_SECONDS)
            elif time.monotonic() - self._waiting_since > THROTTLE_SECONDS:
                self.get_logger().info(f"waiting for {', '.join(missing)}", throttle_duration_sec=THROTTLE_SECONDS)
            return
        self._start_timer.cancel()
        self._do(self.control.start())

    def _on_reset_answer(self, future) -> None:
        if future is self._reset_future:      # not the answer to a reset given up on
            self._do(self.control.reset_answered(future.result().step))

    def _on_world_silent(self) -> None:
        self._do(self.control.world_silent(self.world_timeout))

    def _on_veto_timeout(self) -> None:
        self._do(self.control.veto_late())


def main(args=None) -> int:
    return run_node("random_walk", RandomWalkNode, args)


if __name__ == "__main__":
    sys.exit(main())
