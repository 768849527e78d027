"""``lifecycle_manager``: brings the managed nodes named in ``node_names`` up, one after the other, configure then
activate, as Nav2's lifecycle manager does, and says when each is active. An answer lost on its way is not waited
for: after ``transition_timeout`` the node's state is asked (``uav_collision_common.bring_up``). A node that
refuses a transition says why in its own line; this one names it and reports ERROR on ``/diagnostics``."""

import sys
import time

from rclpy.node import Node

from uav_collision_common.duplicates import claim_name
from uav_collision_common.bring_up import ANSWER_TIMEOUT, BringUp
from uav_collision_common.diagnostics import ERROR, OK, WARN, report_diagnostics
from uav_collision_common.endpoints import steady_timer
from uav_collision_common.node_runner import run_node
from uav_collision_common.parameters import declare
from uav_grid_sim.settings import Setting

NODE_NAMES = Setting("node_names", "learner", "the managed nodes to bring up, in this order: comma-separated names, "
                     "relative to this node's namespace or full (/uav1/learner)")
STEP_SECONDS = 0.05
WAITING_SAID_EVERY_SECONDS = 5.0


def node_names(text: str) -> list:
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise ValueError(f"node_names: expected at least one node name, got {text!r}")
    return names


class LifecycleManagerNode(Node):
    def __init__(self):
        super().__init__("lifecycle_manager")
        claim_name(self)          # before any endpoint: a second one does nothing
        timeout = declare(self, ANSWER_TIMEOUT)
        self.bring_ups = [BringUp(self, name, timeout) for name in node_names(declare(self, NODE_NAMES))]
        self._waiting_said = time.monotonic()
        steady_timer(self, STEP_SECONDS, self._step)
        report_diagnostics(self, self._diagnosis)

    def _current(self):
        return next((bring_up for bring_up in self.bring_ups if not bring_up.done), None)

    def _step(self) -> None:
        bring_up, now = self._current(), time.monotonic()
        if bring_up is None or bring_up.refused:
            return
        bring_up.step(now)
        if bring_up.done:
            self.get_logger().info(f"{bring_up.target} is active")
            self._waiting_said = now
        elif bring_up.refused:
            self.get_logger().error(f"{bring_up.target} refused to {bring_up.refused} (its own line says why)")
        elif now - self._waiting_said >= WAITING_SAID_EVERY_SECONDS:
            what = "to answer" if bring_up.listening() else "its lifecycle services"
            self.get_logger().info(f"waiting for {bring_up.target} {what} ({bring_up.verb})")
            self._waiting_said = now

    def _diagnosis(self):
        bring_up = self._current()
        states = {ours.target: "active" if ours.done else f"refused to {ours.refused}" if ours.refused else
                  ours.verb for ours in self.bring_ups}
        if bring_up is None:
            return OK, "every node is active", states
        if bring_up.refused:
            return ERROR, f"{bring_up.target} refused to {bring_up.refused}", states
        return WARN, f"bringing up {bring_up.target}: {bring_up.verb}", states


def main(args=None) -> int:
    return run_node("lifecycle_manager", LifecycleManagerNode, args)


if __name__ == "__main__":
    sys.exit(main())
