"""``grid_sim``: the grid world as a ROS 2 node. It owns the world; everything else sees it through topics.

Publishes ``range`` (sensor_msgs/Range after REP 117: metres along the ray, +inf when nothing is in range) and
each further sensor's on ``range_left_45``, ``range_right_90``, ``range_back``, ... (``sensors``), ``odom``
(nav_msgs/Odometry: the cell centre, the heading as yaw, the motion of the step in metres and radians per second of
simulated time), ``collision``, ``map`` (transient local), ``/clock`` (simulated time: step k is k * 0.1 s) and,
where tf2_msgs is installed, ``/tf`` and ``/tf_static`` (map -> odom -> base_link -> range_sensor and each further
sensor's range_sensor_left_45, ..., turned by its angle: REP 105 frames with ``frame_prefix``, REP 103 angles). In a
world with movers, also ``movers`` (visualization_msgs/MarkerArray, a cube each) and ``occupancy`` (the map with
the movers in it) at every step. Subscribes ``cmd_vel`` (one action per Twist, decoded by
``uav_grid_sim.wire``). Service ``reset`` (uav_collision_msgs/Reset) puts the UAV back at the start.
"""

import array
import math
import sys

from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Range
from uav_collision_msgs.msg import CollisionEvent
from visualization_msgs.msg import Marker, MarkerArray

from uav_collision_common.duplicates import claim_name
from uav_collision_common.diagnostics import OK, report_diagnostics
from uav_collision_common.endpoints import available, publisher, service, steady_timer, subscription
from uav_collision_common.matching import MatchedOutbox
from uav_collision_common.node_runner import run_node
from uav_collision_common.parameters import declare, declare_config, on_change
from uav_grid_sim.grid import MapSpec
from uav_grid_sim.motion import HEADING_COUNT, Action
from uav_grid_sim.noise import NoiseModel
from uav_grid_sim.sensor import MAX_RANGE, SENSORS, parse_sensors
from uav_grid_sim.settings import Setting
from uav_grid_sim.wire import (
    CELL_SIZE,
    USE_STAMPED,
    CommandError,
    command_parts,
    decode_twist,
    is_stop,
    range_limits,
    range_metres,
    step_motion,
    step_stamp,
)
from uav_grid_sim.world import World

MAP_FRAME = "map"
LOG_EVERY_SECONDS = 5.0      # a repeated warning (every ignored or refused cmd_vel) at most this often
FIELD_OF_VIEW = 0.01         # radians: the simulated sensor is a ray along the heading
MOVER_COLOUR = (0.6, 0.25, 0.8)

SEED = Setting("seed", 0, "seed of the random map, of its random movers' moves and of the noise", low=0,
               high=2**31 - 1)
FRAME_PREFIX = Setting("frame_prefix", "", "prefix of this UAV's frames (odom, base_link, range_sensor), e.g. uav1/; "
                       "map is shared")
STEP_RATE = Setting("step_rate", 0.0, "0: lockstep, each command steps the world at once; > 0: steps per second, the "
                    "latest command received since the last step is applied, and the sensor stream is published at "
                    "that rate", low=0.0, high=1000.0, runtime=True)
REPEAT_AFTER = Setting("repeat_after", 0.5, "seconds without a command before a lockstep simulator in a run "
                       "publishes the same step's state again, and again at that interval until a command comes: a "
                       "reading lost on a best-effort link, or published before a subscriber had matched, is made up "
                       "for; 0: never", low=0.0, high=3600.0, runtime=True)
SPEED = Setting("speed", 1, "cells per forward move; a forward cmd_vel sets it too, and this shows it", low=1, high=3,
                runtime=True)


class GridSimNode(Node):
    def __init__(self, cli_args=None):
        """``cli_args``: this node's own ROS arguments, when it shares its process (``composition``)."""
        super().__init__("grid_sim", cli_args=cli_args)
        claim_name(self)          # before any endpoint: a second one does nothing
        seed = declare(self, SEED)
        grid = declare_config(self, MapSpec).build(seed)
        self.cell_size, self.stamped = declare(self, CELL_SIZE), declare(self, USE_STAMPED)
        prefix = declare(self, FRAME_PREFIX)
        step_rate = declare(self, STEP_RATE)
        max_range = declare(self, MAX_RANGE)
        sensors = parse_sensors(declare(self, SENSORS), max_range)
        self.world = World(grid, max_range, declare(self, SPEED), sensors, declare_config(self, NoiseModel), seed)
        self.frames = {name: prefix + name for name in ("odom", "base_link")}
        self.sensor_frames = [prefix + "range_sensor" + sensor.suffix for sensor in sensors]
        self.step = 0
        self._motion = (0.0, 0.0)        # of the last step, for odometry
        self._pending = None
        self._tick_timer = None
        self._repeat_timer = steady_timer(self, 1.0, self._on_idle, autostart=False)
        self.collisions, self.step_rate = 0, step_rate

        self.range_publishers = [publisher(self, "range", suffix=sensor.suffix) for sensor in sensors]
        self.odom_publisher = publisher(self, "odom")
        self.mover_publishers = (publisher(self, "movers"), publisher(self, "occupancy")) if grid.movers else None
        self._movers_out = self._mover_messages() if grid.movers else None
        self.collision_publisher = publisher(self, "collision")
        self.map_publisher = publisher(self, "map")
        self.clock_publisher = publisher(self, "/clock")
        self.tf_publisher = publisher(self, "/tf") if available("/tf") else None
        self.outbox = MatchedOutbox(self, [*self.range_publishers, self.odom_publisher, *(self.mover_publishers or ()),
                                           self.collision_publisher, self.clock_publisher,
                                           *([self.tf_publisher] if self.tf_publisher else [])])
        subscription(self, "cmd_vel", self._on_command, stamped=self.stamped)
        service(self, "reset", self._on_reset)
        self._set_step_rate(step_rate)
        self._set_repeat_after(declare(self, REPEAT_AFTER))
        on_change(self, {SPEED: self.world.set_speed, STEP_RATE: self._set_step_rate,
                         REPEAT_AFTER: self._set_repeat_after})
        report_diagnostics(self, self._diagnostics)
        self.map_publisher.publish(self._map_message())
        if self.tf_publisher is not None:
            self.tf_static_publisher = publisher(self, "/tf_static")     # kept: it serves late subscribers
            self.tf_static_publisher.publish(self._static_transforms())
        self._publish_state()
        self.get_logger().info(f"{grid.width} x {grid.height} map, start {grid.start}, {len(grid.movers)} movers, "
                               f"sensors at {', '.join(str(sensor.angle) for sensor in sensors)} degrees, "
                               f"{'lockstep' if step_rate == 0 else f'{step_rate} steps/s'}")

    def _diagnostics(self) -> tuple:
        pose = self.world.pose
        state = "waiting for a reset after a collision" if self.world.crashed else "stepping"
        return OK, state, {"step": self.step, "collisions": self.collisions, "speed": self.world.speed,
                           "step_rate": self.step_rate or "lockstep", "pose": f"{pose.x}, {pose.y}, {pose.heading}",
                           "map": f"{self.world.grid.width} x {self.world.grid.height}",
                           "movers": len(self.world.movers), "sensors": len(self.world.sensors)}

    def _set_step_rate(self, rate: float) -> None:
        self.step_rate = rate
        if self._tick_timer is not None:
            self.destroy_timer(self._tick_timer)
            self._tick_timer = None
        if rate > 0:
            self._tick_timer = steady_timer(self, 1.0 / rate, self._on_tick)
        elif self._pending is not None:       # back to lockstep: what waited for a tick steps at once
            self._tick_timer = steady_timer(self, 0.001, self._apply_pending)   # not inside this callback

    def _set_repeat_after(self, seconds: float) -> None:
        self.repeat_after = seconds
        if seconds > 0:
            self._repeat_timer.timer_period_ns = int(seconds * 1e9)
            self._repeat_timer.reset()
        else:
            self._repeat_timer.cancel()

    def _on_idle(self) -> None:
        """In lockstep nothing else would publish again: each step's readings go out once, on its command. Step 0
        too, the state before any run: the learner leaves it out, but a safety filter started later needs a reading
        to pass a controller's first turn on."""
        if self.step_rate == 0 and not self.world.crashed and not self.outbox.waiting:
            self._publish_state()

    def _apply_pending(self) -> None:
        self.destroy_timer(self._tick_timer)
        self._tick_timer = None
        if self._pending is not None and not self.world.crashed:
            command, self._pending = self._pending, None
            self._apply(command)

    def _on_command(self, message) -> None:
        linear, angular = command_parts(message, self.stamped)
        if is_stop(linear, angular):          # the latest command wins: a stop cancels one waiting for a tick
            self._pending = None
            self.get_logger().debug("a stop (all-zero cmd_vel): the world does not step")
            return
        try:
            command = decode_twist(linear, angular, self.cell_size)
        except CommandError as error:
            self.get_logger().error(f"rejected: {error}", throttle_duration_sec=LOG_EVERY_SECONDS)
            return
        if self.world.crashed:
            self.get_logger().warning("ignored cmd_vel: the run ended in a collision; call reset",
                                      throttle_duration_sec=LOG_EVERY_SECONDS)
            return
        if self._tick_timer is not None:
            self._pending = command
        else:
            self._apply(command)

    def _on_tick(self) -> None:
        """A step if a command waits, else the same step's state again: a sensor streams at its rate, and
        simulated time stands still while nothing moves."""
        if self._pending is not None and not self.world.crashed:
            command, self._pending = self._pending, None
            self._apply(command)
        else:
            self._publish_state()

    def _apply(self, command) -> None:
        if command.action == Action.FORWARD and command.speed != self.world.speed:
            self.set_parameters([Parameter("speed", value=command.speed)])     # the parameter shows the speed
        before = self.world.pose
        result = self.world.step(command.action)
        self.step += 1
        if result.collided:
            self.collisions += 1
            event = CollisionEvent(step=self.step, x=result.pose.x, y=result.pose.y,
                                   heading=result.pose.heading, speed=self.world.speed)
            event.header.stamp.sec, event.header.stamp.nanosec = step_stamp(self.step)
            event.header.frame_id = self.frames["base_link"]
            self.outbox.send([(self.collision_publisher, event), self._clock_message()])
            self.get_logger().info(f"collision at step {self.step}: ({result.pose.x}, {result.pose.y}), "
                                   f"heading {result.pose.heading}, speed {self.world.speed}")
        else:
            self._motion = step_motion(before, result.pose, self.cell_size)
            self._publish_state()

    def _on_reset(self, request, response):
        self.world.reset()
        self._pending = None
        self.step += 1
        self._motion = (0.0, 0.0)
        self._publish_state()
        response.success, response.step = True, self.step
        response.message = f"reset to the start at step {self.step}"
        return response

    def _clock_message(self) -> tuple:
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = step_stamp(self.step)
        return self.clock_publisher, clock

    def _readings(self, stamp) -> list:
        """Every sensor's Range of the current step, each along its own ray."""
        pose, cell = self.world.pose, self.cell_size
        messages = []
        for sensor, frame, cells in zip(self.world.sensors, self.sensor_frames, self.world.readings):
            heading = (pose.heading + sensor.turns) % HEADING_COUNT
            min_range, max_range = range_limits(heading, cell, sensor.max_range)
            reading = Range(radiation_type=Range.INFRARED, field_of_view=FIELD_OF_VIEW, min_range=min_range,
                            max_range=max_range, range=range_metres(cells, heading, cell, sensor.max_range))
            reading.header.frame_id, reading.header.stamp = frame, stamp
            messages.append(reading)
        return messages

    def _publish_state(self) -> None:
        """The readings and odometry of the current step, all with its simulated stamp, the movers, and the clock,
        through the outbox: held while a subscriber the graph shows has not matched, so none misses the step."""
        pose, cell = self.world.pose, self.cell_size
        odom = Odometry(child_frame_id=self.frames["base_link"])
        odom.header.frame_id = self.frames["odom"]
        odom.header.stamp.sec, odom.header.stamp.nanosec = step_stamp(self.step)
        odom.pose.pose.position.x, odom.pose.pose.position.y = (pose.x + 0.5) * cell, (pose.y + 0.5) * cell
        yaw = pose.heading * math.pi / 4
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = self._motion
        messages = [self._clock_message()]
        if self.mover_publishers is not None:
            messages += zip(self.mover_publishers, self._mover_state(odom.header.stamp))
        messages += zip(self.range_publishers, self._readings(odom.header.stamp))
        messages.append((self.odom_publisher, odom))
        if self.tf_publisher is not None:
            messages.append((self.tf_publisher, self._transforms(odom)))
        self.outbox.send(messages)
        if self.repeat_after > 0:
            self._repeat_timer.reset()      # the countdown to a repeat starts over

    def _mover_messages(self) -> tuple:
        """The movers' MarkerArray and occupancy grid, made once: each step moves the cubes and marks the cells."""
        cell = self.cell_size
        markers = MarkerArray()
        for index in range(len(self.world.grid.movers)):
            marker = Marker(ns="movers", id=index, type=Marker.CUBE, action=Marker.ADD)
            marker.header.frame_id = MAP_FRAME
            marker.pose.orientation.w = 1.0
            marker.scale.x = marker.scale.y = marker.scale.z = cell
            marker.color.r, marker.color.g, marker.color.b = MOVER_COLOUR
            marker.color.a = 1.0
            markers.markers.append(marker)
        occupancy = self._map_message()
        return markers, occupancy, array.array("b", occupancy.data)

    def _mover_state(self, stamp) -> tuple:
        """The movers as cubes in the map frame (an id each, so RViz moves them), and the map with them in it."""
        markers, occupancy, static = self._movers_out
        cell, width = self.cell_size, self.world.grid.width
        cells = array.array("b", static)
        for marker, (x, y) in zip(markers.markers, self.world.mover_cells):
            marker.header.stamp = stamp
            marker.pose.position.x, marker.pose.position.y = (x + 0.5) * cell, (y + 0.5) * cell
            cells[y * width + x] = 100
        occupancy.header.stamp, occupancy.data = stamp, cells
        return markers, occupancy

    def _transforms(self, odom):
        body = TransformStamped(header=odom.header, child_frame_id=odom.child_frame_id)
        body.transform.translation.x = odom.pose.pose.position.x
        body.transform.translation.y = odom.pose.pose.position.y
        body.transform.rotation = odom.pose.pose.orientation
        return self.tf_publisher.msg_type(transforms=[body])

    def _static_transforms(self):
        """map -> odom (odometry here is exact) and base_link -> each sensor's frame (the rays start at the body,
        each turned by its sensor's angle, counter-clockwise positive as REP 103 has it)."""
        links = [(MAP_FRAME, self.frames["odom"], 0)] + [
            (self.frames["base_link"], frame, sensor.angle) for sensor, frame in zip(self.world.sensors,
                                                                                    self.sensor_frames)]
        transforms = []
        for parent, child, degrees in links:
            transform = TransformStamped(child_frame_id=child)
            transform.header.frame_id = parent
            yaw = math.radians(degrees)
            transform.transform.rotation.z, transform.transform.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
            transforms.append(transform)
        return self.tf_publisher.msg_type(transforms=transforms)     # tf2_msgs/TFMessage, where installed

    def _map_message(self) -> OccupancyGrid:
        grid = self.world.grid
        message = OccupancyGrid()
        message.header.frame_id = MAP_FRAME
        message.info.resolution = float(self.cell_size)
        message.info.width, message.info.height = grid.width, grid.height
        message.info.origin.orientation.w = 1.0
        message.data = [100 if blocked else 0 for blocked in grid.blocked.ravel().tolist()]  # row-major from y = 0
        return message


def main(args=None) -> int:
    return run_node("grid_sim", GridSimNode, args)


if __name__ == "__main__":
    sys.exit(main())
