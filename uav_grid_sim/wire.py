"""The wire format of the stack's messages: one discrete action in a ``geometry_msgs/Twist`` on ``cmd_vel``,
a reading, a pose and a step read back from grid_sim's ``Range`` and ``Odometry``, and the simulated clock.

Plain numbers and duck-typed messages (no ROS import), so the simulator, the nodes, the recorder and the tests
share one codec, and it is tested without rclpy.

A cmd_vel message is exactly one action, all other components zero:
  rotate left   angular.z = +pi/4 (one 45-degree turn counter-clockwise)
  rotate right  angular.z = -pi/4
  forward       linear.x  = speed * cell_size, speed 1, 2 or 3 cells (metres per step); it also sets the speed
An all-zero Twist is a stop (``is_stop``): no action, no step. Anything else (NaN or infinite values, a turn
and a move at once, another angle or speed) is refused with a ``CommandError`` naming the value.
"""

import math
from dataclasses import dataclass
from typing import Optional

from uav_grid_sim.motion import HEADING_COUNT, SPEEDS, Action, Pose
from uav_grid_sim.settings import Setting

TURN = math.pi / 4
TOLERANCE = 1e-6
# Simulated time: step k is stamped k * STEP_PERIOD_NS, whatever the wall-clock rate of stepping,
# so a reading's stamp also names its step.
STEP_PERIOD_NS = 100_000_000
STEP_SECONDS = STEP_PERIOD_NS / 1e9

USE_STAMPED = Setting("use_stamped", False, "cmd_vel and cmd_vel_in carry geometry_msgs/TwistStamped (as "
                      "ros2_control's diff_drive_controller takes in Jazzy; twist_mux's and Nav2's name) instead "
                      "of Twist")
CELL_SIZE = Setting("cell_size", 1.0, "metres per cell: grid_sim's, and every node that reads or sends its messages "
                    "must use the same", low=0.001, high=1000.0)


class CommandError(ValueError):
    """A cmd_vel that is not exactly one valid action."""


@dataclass(frozen=True)
class Command:
    action: Action
    speed: Optional[int] = None     # only for FORWARD


def decode_twist(linear: tuple, angular: tuple, cell_size: float) -> Command:
    """``linear`` and ``angular`` are the (x, y, z) of a Twist."""
    components = {"linear.x": linear[0], "linear.y": linear[1], "linear.z": linear[2],
                  "angular.x": angular[0], "angular.y": angular[1], "angular.z": angular[2]}
    for name, value in components.items():
        if not math.isfinite(value):
            raise CommandError(f"cmd_vel {name}={value} is not a finite number")
    for name in ("linear.y", "linear.z", "angular.x", "angular.y"):
        if components[name] != 0.0:
            raise CommandError(f"cmd_vel {name}={components[name]} must be 0; only linear.x (forward) and "
                               f"angular.z (turn) carry an action")
    move, turn = linear[0], angular[2]
    if move and turn:
        raise CommandError(f"cmd_vel holds a turn (angular.z={turn}) and a move (linear.x={move}); "
                           f"send one action per message")
    if turn:
        if abs(abs(turn) - TURN) > TOLERANCE:
            raise CommandError(f"cmd_vel angular.z={turn} is not +-{TURN:.6f} (one 45-degree turn)")
        return Command(Action.ROTATE_LEFT if turn > 0 else Action.ROTATE_RIGHT)
    if move:
        cells = move / cell_size          # may overflow to infinity for a huge move and a small cell
        speed = round(cells) if math.isfinite(cells) else None
        if speed not in SPEEDS or abs(cells - speed) > TOLERANCE:
            raise CommandError(f"cmd_vel linear.x={move} is not 1, 2 or 3 cells of {cell_size} m "
                               f"(expected one of {[s * cell_size for s in SPEEDS]})")
        return Command(Action.FORWARD, speed)
    raise CommandError("cmd_vel is all zero: no action; send a turn (angular.z) or a forward move (linear.x)")


def is_stop(linear: tuple, angular: tuple) -> bool:
    """An all-zero Twist: a stop, which Nav2 and every teleop send routinely. It is no action: the world does not
    step (in lockstep nothing moves until the next action), and nothing is refused."""
    return not any(linear) and not any(angular)


def encode_twist(command: Command, cell_size: float) -> tuple:
    """(linear, angular) (x, y, z) triples for a command; the inverse of ``decode_twist``."""
    if command.action == Action.FORWARD:
        return (command.speed * cell_size, 0.0, 0.0), (0.0, 0.0, 0.0)
    turn = TURN if command.action == Action.ROTATE_LEFT else -TURN
    return (0.0, 0.0, 0.0), (0.0, 0.0, turn)


def fill_twist(twist, command: Command, cell_size: float):
    """Writes the command into a geometry_msgs/Twist (anything with linear and angular x, y, z); returns it."""
    (twist.linear.x, twist.linear.y, twist.linear.z), (twist.angular.x, twist.angular.y, twist.angular.z) = \
        encode_twist(command, cell_size)
    return twist


def twist_of(message, stamped: bool):
    """The Twist inside a command message (a TwistStamped's ``twist`` with ``stamped``)."""
    return message.twist if stamped else message


def command_parts(message, stamped: bool) -> tuple:
    """(linear, angular) (x, y, z) of a command message, as ``decode_twist`` and ``is_stop`` take them."""
    twist = twist_of(message, stamped)
    return (twist.linear.x, twist.linear.y, twist.linear.z), (twist.angular.x, twist.angular.y, twist.angular.z)


def fill_command(message, command: Command, cell_size: float, stamped: bool):
    """Writes the command into a Twist, or into a TwistStamped's twist with ``stamped`` (its header is the
    sender's to stamp); returns the message."""
    fill_twist(twist_of(message, stamped), command, cell_size)
    return message


def message_step(message) -> int:
    """The step of a message grid_sim stamped (anything with header.stamp.sec and .nanosec)."""
    return stamp_step(message.header.stamp.sec, message.header.stamp.nanosec)


def ray_step(heading: int, cell_size: float) -> float:
    """Metres between neighbouring cell centres along a heading: a diagonal step crosses sqrt(2) cells."""
    return cell_size * (math.sqrt(2.0) if heading % 2 else 1.0)


def range_metres(cells: int, heading: int, cell_size: float, max_cells: int) -> float:
    """A reading as REP 117 reports it: the distance along the ray in metres, +inf when nothing is within
    range (the sensor's cap, ``max_cells``)."""
    return math.inf if cells >= max_cells else cells * ray_step(heading, cell_size)


def range_limits(heading: int, cell_size: float, max_cells: int) -> tuple:
    """(min_range, max_range) of a Range along ``heading``: one cell, and the farthest detection."""
    step = ray_step(heading, cell_size)
    return step, (max_cells - 1) * step


def cells_of(reading, heading: int, cell_size: float) -> int:
    """The reading of a sensor_msgs/Range from grid_sim in cells, along ``heading`` (from the step's odometry);
    +inf is the sensor's cap, one cell past its ``max_range``."""
    step = ray_step(heading, cell_size)
    if math.isinf(reading.range):
        return round(reading.max_range / step) + 1
    return round(reading.range / step)


def step_motion(before: Pose, after: Pose, cell_size: float) -> tuple:
    """(linear x, angular z) of the body over one step, in metres and radians per second of simulated time."""
    if after.heading != before.heading:
        turn = TURN if (after.heading - before.heading) % HEADING_COUNT == 1 else -TURN
        return 0.0, turn / STEP_SECONDS
    cells = max(abs(after.x - before.x), abs(after.y - before.y))
    return cells * ray_step(after.heading, cell_size) / STEP_SECONDS, 0.0


def pose_of(odom, cell_size: float) -> Pose:
    """The cell and heading in a nav_msgs/Odometry from grid_sim (position at the cell centre, yaw)."""
    position, orientation = odom.pose.pose.position, odom.pose.pose.orientation
    yaw = 2 * math.atan2(orientation.z, orientation.w)
    return Pose(math.floor(position.x / cell_size), math.floor(position.y / cell_size),
                round(yaw / (math.pi / 4)) % HEADING_COUNT)


def step_stamp(step: int) -> tuple:
    """(sec, nanosec) of a step on the simulated clock."""
    return divmod(step * STEP_PERIOD_NS, 1_000_000_000)


def stamp_step(sec: int, nanosec: int) -> int:
    return (sec * 1_000_000_000 + nanosec) // STEP_PERIOD_NS
