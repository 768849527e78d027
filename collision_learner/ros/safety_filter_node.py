"""``safety_filter``: the learned veto as a safety layer between any controller and the UAV, a
``safety_gate.SafetyGate`` behind ROS topics.

Takes ``cmd_vel_in`` from any controller (a planner, a script, a joystick, ``teleop_key``) and forwards to
``cmd_vel`` what the gate passes: one command per reading, a forward move only on a fresh veto of the reading it
will act on that allows forward at the move's own speed (``SafetyVeto.veto_at_speed``), and nothing it cannot
decode. The cell size is grid_sim's, from the ``map`` it publishes (``cell_size`` until the map comes).
``~/state`` says what it did with each command and why; ``~/enable`` (std_srvs/SetBool) switches it off and on,
and ``monitor_only`` passes everything while saying what it would have dropped.
"""

import math
import sys
import time

from uav_collision_msgs.msg import SafetyFilterState

from collision_learner.core.safety_gate import DROPPED, HELD, PASSED, WOULD_DROP, SafetyGate
from collision_learner.ros.publisher_watch import PublisherWatch
from uav_collision_common.diagnostics import OK, WARN, report_diagnostics
from uav_collision_common.endpoints import publisher, service, steady_timer, subscription
from uav_collision_common.managed import ManagedNode
from uav_collision_common.node_runner import run_node
from uav_collision_common.parameters import declare, on_change
from uav_grid_sim.settings import Setting
from uav_grid_sim.wire import CELL_SIZE, USE_STAMPED, CommandError, command_parts, decode_twist, is_stop, message_step

LOG_EVERY_SECONDS = 2.0
TICK_SECONDS = 0.05
# Longer than grid_sim's repeat_after (0.5 s), after which an idle step's reading, and a live learner's veto of it,
# come again: at 0.5 a forward key pressed just before a repeat was dropped as stale.
FILTER_VETO_TIMEOUT = Setting("veto_timeout", 1.0, "seconds a reading's veto stays fresh: a forward move on an older "
                              "one, or one that waited longer for its veto, is dropped", low=0.001, high=3600.0,
                              runtime=True)
MONITOR_ONLY = Setting("monitor_only", False, "pass every command, and say in ~/state and the log what would have "
                       "been dropped", runtime=True)
ACTIONS = {PASSED: SafetyFilterState.PASSED, HELD: SafetyFilterState.HELD, DROPPED: SafetyFilterState.DROPPED,
           WOULD_DROP: SafetyFilterState.WOULD_DROP}


class SafetyFilterNode(ManagedNode):
    def __init__(self):
        """Parameters only: the gate and every endpoint come with ``configure``."""
        super().__init__("safety_filter")
        self.cell_size, self.stamped = declare(self, CELL_SIZE), declare(self, USE_STAMPED)
        self.veto_timeout, self.monitor_only = declare(self, FILTER_VETO_TIMEOUT), declare(self, MONITOR_ONLY)
        self.watch = PublisherWatch(self)     # who publishes the vetoes: looked up before, too, and never forgotten
        self.gate = None
        on_change(self, {FILTER_VETO_TIMEOUT: self._set_veto_timeout, MONITOR_ONLY: self._set_monitor_only})

    def configure(self) -> None:
        """A new gate, so a filter configured again judges from a clean slate."""
        self.gate = SafetyGate(self.veto_timeout, lambda: self.watch.obeyed("veto"), self._not_obeyed)
        self.gate.monitor_only = self.monitor_only
        self.commands = publisher(self, "cmd_vel", stamped=self.stamped)
        self.state_publisher = publisher(self, "safety_filter/state")
        subscription(self, "cmd_vel_in", self.when_active(self._on_command), stamped=self.stamped)
        subscription(self, "range", self.when_active(
            lambda reading: self._carry_out(self.gate.reading(message_step(reading), time.monotonic()))))
        subscription(self, "veto", self.when_active(
            lambda veto: self._carry_out(self.gate.answer(veto, time.monotonic()))))
        subscription(self, "map", self._on_map, catch_up=True)
        service(self, "safety_filter/enable", self._on_enable)
        steady_timer(self, TICK_SECONDS, self.when_active(lambda: self._carry_out(self.gate.tick(time.monotonic()))))
        report_diagnostics(self, self._diagnostics)

    def _diagnostics(self) -> tuple:
        gate = self.gate
        now = time.monotonic()
        age = None if gate.reading_time is None else now - gate.reading_time
        veto_age = None if gate.veto_time is None else now - gate.veto_time
        values = {"passed": gate.passed, "dropped": gate.dropped, "enabled": gate.enabled,
                  "monitor only": gate.monitor_only, "latest reading": gate.latest_step,
                  "reading age (s)": "none yet" if age is None else f"{age:.2f}",
                  "veto age (s)": "none yet" if veto_age is None else f"{veto_age:.2f}",
                  "cell size (m)": self.cell_size}
        if not gate.enabled or gate.monitor_only:
            return WARN, "not filtering: " + ("disabled" if not gate.enabled else "monitor only"), values
        if age is None or age > gate.veto_timeout:
            return WARN, "stale: no fresh reading, forward moves are dropped", values
        return OK, "filtering", values

    def _set_veto_timeout(self, seconds: float) -> None:
        self.veto_timeout = seconds
        if self.gate is not None:
            self.gate.veto_timeout = seconds

    def _set_monitor_only(self, monitor_only: bool) -> None:
        self.monitor_only = monitor_only
        if self.gate is not None:
            self.gate.monitor_only = monitor_only

    def _not_obeyed(self) -> str:
        strangers = ", ".join(self.watch.strangers["veto"])
        return f"{strangers} publish vetoes besides {self.watch.learner}" if strangers else \
            f"{self.watch.learner} is not yet seen publishing the vetoes"

    def _on_map(self, grid) -> None:
        """grid_sim's cell size is what its commands are made of: a cell_size parameter that differs would decode
        speed-3 moves as something else."""
        resolution = float(grid.info.resolution)
        if resolution > 0 and not math.isclose(resolution, self.cell_size):
            self.get_logger().warning(f"cell_size is {self.cell_size} m but grid_sim's map has cells of {resolution} "
                                      f"m: using the map's")
            self.cell_size = resolution

    def _on_command(self, message) -> None:
        """The message is passed on as it came (the same type on both sides)."""
        linear, angular = command_parts(message, self.stamped)
        if is_stop(linear, angular):
            self._carry_out(self.gate.stop(message))
            return
        try:
            command = decode_twist(linear, angular, self.cell_size)
            action, speed, error = command.action, command.speed, ""
        except CommandError as refused:
            action, speed, error = None, None, str(refused)
        self._carry_out(self.gate.command(message, action, speed, error, time.monotonic()))

    def _carry_out(self, verdicts: list) -> None:
        for verdict in verdicts:
            if verdict.command is not None:
                self.commands.publish(verdict.command)
            if verdict.action in (DROPPED, WOULD_DROP):
                self.get_logger().warning(f"{'would drop' if verdict.action == WOULD_DROP else 'dropped'} a command: "
                                          f"{verdict.reason} ({self.gate.dropped} dropped so far)",
                                          throttle_duration_sec=LOG_EVERY_SECONDS)
            state = SafetyFilterState(action=ACTIONS[verdict.action], reason=verdict.reason,
                                      step=verdict.step or 0, enabled=self.gate.enabled,
                                      monitor_only=self.gate.monitor_only, passed=self.gate.passed,
                                      dropped=self.gate.dropped)
            state.header.stamp = self.get_clock().now().to_msg()
            self.state_publisher.publish(state)

    def _on_enable(self, request, response):
        self.gate.enabled = request.data
        response.success = True
        response.message = "the filter judges every command" if request.data else \
            "the filter is off: every command passes unjudged"
        self.get_logger().info(response.message)
        return response


def main(args=None) -> int:
    return run_node("safety_filter", SafetyFilterNode, args)


if __name__ == "__main__":
    sys.exit(main())
