"""``safety_filter``: the learned veto as a safety layer between any controller and the UAV.

Takes ``cmd_vel_in`` from any controller (a planner, a script, a joystick, ``teleop_key``) and forwards each
command to ``cmd_vel``, except a forward move that the learner's veto for the current reading does not allow:
that one is dropped and logged (throttled). A forward move is allowed only by a veto that answers the latest
``range`` reading, says "not vetoed" and is for the speed of the move; no answer yet counts as a veto, so the
filter fails safe, and so does a veto while a node other than ``learner_node`` publishes on ``veto``. Turns
always pass, and so does a message that is not one action (grid_sim refuses it with its own error).
"""

import sys

from rclpy.node import Node

from collision_learner.ros.publisher_watch import PublisherWatch
from uav_grid_sim.motion import Action
from uav_collision_common.endpoints import publisher, subscription
from uav_collision_common.parameters import declare
from uav_collision_common.node_runner import run_node
from uav_grid_sim.ros.wire import CELL_SIZE, CommandError, decode_twist, message_step

LOG_EVERY_SECONDS = 2.0


class SafetyFilterNode(Node):
    def __init__(self):
        super().__init__("safety_filter")
        self.cell_size = declare(self, CELL_SIZE)
        self.latest_step = None          # of the latest reading
        self.veto = None                 # the latest veto
        self.passed = self.dropped = 0
        self.commands = publisher(self, "cmd_vel")
        subscription(self, "cmd_vel_in", self._on_command)
        subscription(self, "range", self._on_range)
        subscription(self, "veto", self._on_veto)
        self.watch = PublisherWatch(self)

    def _on_range(self, reading) -> None:
        self.latest_step = message_step(reading)

    def _on_veto(self, veto) -> None:
        self.veto = veto

    def refusal(self, speed: int):
        """Why a forward move at ``speed`` may not go now, or None if it may."""
        veto = self.veto
        if self.latest_step is None:
            return "no reading yet"
        if veto is None or veto.step != self.latest_step:
            return f"no veto yet for the reading of step {self.latest_step}"
        if not self.watch.obeyed("veto"):
            strangers = ", ".join(self.watch.strangers["veto"])
            return f"{strangers} publish vetoes besides {self.watch.learner}" if strangers else \
                f"{self.watch.learner} is not yet seen publishing the vetoes"
        if veto.veto:
            return f"the learner vetoes forward at step {veto.step} (collision probability " \
                   f"{veto.collision_probability:.2f})"
        if veto.speed != speed:
            return f"the veto of step {veto.step} is for speed {veto.speed}, not {speed}"
        return None

    def _on_command(self, twist) -> None:
        try:
            command = decode_twist((twist.linear.x, twist.linear.y, twist.linear.z),
                                   (twist.angular.x, twist.angular.y, twist.angular.z), self.cell_size)
        except CommandError:
            command = None               # not one action: grid_sim refuses it and says why
        if command is not None and command.action == Action.FORWARD:
            reason = self.refusal(command.speed)
            if reason is not None:
                self.dropped += 1
                self.get_logger().warning(f"dropped a forward move: {reason} ({self.dropped} dropped so far)",
                                          throttle_duration_sec=LOG_EVERY_SECONDS)
                return
        self.passed += 1
        self.commands.publish(twist)


def main(args=None) -> int:
    return run_node("safety_filter", SafetyFilterNode, args)


if __name__ == "__main__":
    sys.exit(main())
