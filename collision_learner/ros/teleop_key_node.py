"""``teleop_key``: drive the UAV from the keyboard, one discrete action per key, like turtlesim's
turtle_teleop_key. Publishes ``cmd_vel_in`` so that ``safety_filter`` passes it on to ``cmd_vel`` unless the
learner vetoes the forward move (drive without the filter: ``-r cmd_vel_in:=cmd_vel``).

Keys: left arrow or a: turn left; right arrow or d: turn right; up arrow or w: forward; 1, 2, 3: forward moves go
at that speed from now on (until one is pressed, at the run's speed: the speed of the learner's latest veto, 1
before any); r: reset the world; q: quit.

What the safety filter did with a command it did not pass, and why, it prints from the filter's ``~/state``.
"""

import os
import select
import signal
import sys
import termios
import threading
import tty

from rclpy.node import Node
from uav_collision_msgs.msg import SafetyFilterState
from uav_collision_msgs.srv import Reset

from collision_learner.ros.commands import command_message
from uav_collision_common.duplicates import claim_name
from uav_collision_common.diagnostics import OK, report_diagnostics
from uav_collision_common.endpoints import client, publisher, subscription
from uav_collision_common.node_runner import run_node
from uav_collision_common.parameters import declare
from uav_grid_sim.motion import Action
from uav_grid_sim.wire import CELL_SIZE, USE_STAMPED, Command

KEYS = {"\x1b[D": "left", "a": "left", "\x1b[C": "right", "d": "right", "\x1b[A": "forward", "w": "forward",
        "r": "reset", "q": "quit", "1": 1, "2": 2, "3": 3}
HELP = "teleop_key: arrows (or a, w, d) turn left, go forward, turn right; 1, 2, 3 set the speed; r resets the " \
       "world; q quits"


class TeleopKeyNode(Node):
    def __init__(self):
        super().__init__("teleop_key")
        claim_name(self)          # before any endpoint: a second one does nothing
        if not os.isatty(sys.stdin.fileno()):
            raise ValueError("teleop_key reads the keyboard: run it in a terminal (ros2 run, not ros2 launch)")
        self.cell_size, self.stamped = declare(self, CELL_SIZE), declare(self, USE_STAMPED)
        self.speed, self.chosen = 1, False       # chosen: a number key set the speed; else the run's
        self.commands = publisher(self, "cmd_vel_in", stamped=self.stamped)
        self.reset_client = client(self, "reset")
        subscription(self, "veto", self._on_veto)
        subscription(self, "safety_filter/state", self._on_filter_state)
        self._terminal = termios.tcgetattr(sys.stdin.fileno())
        self._done = threading.Event()
        self._reader = threading.Thread(target=self._read_keys, daemon=True)
        report_diagnostics(self, lambda: (OK, "reading the keyboard", {
            "speed": self.speed, "speed chosen by a key": self.chosen}))
        print(HELP, flush=True)
        tty.setcbreak(sys.stdin.fileno())
        self._reader.start()

    def _on_veto(self, veto) -> None:
        if not self.chosen:
            self.speed = veto.speed or self.speed

    def _on_filter_state(self, state) -> None:
        verdict = {SafetyFilterState.PASSED: "passed", SafetyFilterState.HELD: "held",
                   SafetyFilterState.DROPPED: "dropped", SafetyFilterState.WOULD_DROP: "would drop"}[state.action]
        if state.action != SafetyFilterState.PASSED:
            print(f"  safety_filter {verdict} it: {state.reason}", flush=True)

    def _send(self, command: Command) -> None:
        self.commands.publish(command_message(self, self.commands, command, self.cell_size, self.stamped))

    def _read_keys(self) -> None:
        """The keyboard thread: publishing and calling a service are thread-safe in rclpy."""
        stream = sys.stdin.fileno()
        while not self._done.is_set():
            if not select.select([stream], [], [], 0.2)[0]:
                continue
            key = os.read(stream, 8).decode(errors="replace")
            self.act(KEYS.get(key) or KEYS.get(key[:1]))

    def act(self, what) -> None:
        if what == "quit":
            os.kill(os.getpid(), signal.SIGINT)      # the node stops as on Ctrl-C
        elif what in (1, 2, 3):
            self.speed, self.chosen = what, True
            print(f"speed {what}", flush=True)
        elif what == "reset":
            self.reset_client.call_async(Reset.Request())
            print("reset", flush=True)
        elif what is not None:
            self._send({"left": Command(Action.ROTATE_LEFT), "right": Command(Action.ROTATE_RIGHT),
                        "forward": Command(Action.FORWARD, self.speed)}[what])
            print(what if what != "forward" else f"forward at speed {self.speed}", flush=True)

    def destroy_node(self) -> None:
        self._done.set()
        self._reader.join(timeout=1)
        termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._terminal)
        super().destroy_node()


def main(args=None) -> int:
    return run_node("teleop_key", TeleopKeyNode, args)


if __name__ == "__main__":
    sys.exit(main())
