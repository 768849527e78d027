"""``grid_sim``: the grid world as a ROS 2 node. It owns the world; everything else sees it through topics.

Publishes ``range`` (sensor_msgs/Range, metres, frame ``range_sensor``), ``odom`` (nav_msgs/Odometry in
frame ``map``: the cell centre, the heading as yaw, and in twist.linear.x the speed the UAV moves at, in
metres per step), ``collision`` (uav_collision_msgs/CollisionEvent) and ``map`` (nav_msgs/OccupancyGrid,
transient local). Subscribes ``cmd_vel`` (geometry_msgs/Twist, decoded by ``uav_grid_sim.ros.wire``).
Service ``reset`` (std_srvs/Trigger) puts the UAV back at the start. Every message of step k carries the
simulated stamp k * 0.1 s.
"""

import math
import sys

from nav_msgs.msg import OccupancyGrid, Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import Range
from uav_collision_msgs.msg import CollisionEvent

from uav_grid_sim.grid import generate_map, load_map
from uav_grid_sim.motion import Action
from uav_grid_sim.ros.node_main import declare, publisher, run_node, service, subscription
from uav_grid_sim.ros.wire import CommandError, decode_twist, step_stamp
from uav_grid_sim.world import World

RANGE_FRAME, MAP_FRAME, BODY_FRAME = "range_sensor", "map", "base_link"


class GridSimNode(Node):
    def __init__(self):
        super().__init__("grid_sim")
        width = declare(self, "width", 25, "grid width in cells", low=3, high=1000)
        height = declare(self, "height", 25, "grid height in cells", low=3, high=1000)
        obstacles = declare(self, "obstacle_count", 8, "rectangular obstacles", low=0, high=10000)
        min_size = declare(self, "min_size", 1, "smallest obstacle side, cells", low=1, high=1000)
        max_size = declare(self, "max_size", 4, "largest obstacle side, cells", low=1, high=1000)
        seed = declare(self, "seed", 0, "seed of the random map")
        map_file = declare(self, "map_file", "", (
            "text map ('#' obstacle, '.' free, 'S' start, first line north); overrides the random map"))
        max_range = declare(self, "max_range", 20, "sensor range in cells", low=1, high=1000)
        self.cell_size = declare(self, "cell_size", 1.0, "metres per cell", low=0.001, high=1000.0)
        step_rate = declare(self, "step_rate", 0.0, (
            "0: lockstep, each command steps the world at once; > 0: steps per second, the latest command "
            "received since the last step is applied"), low=0.0, high=1000.0)
        speed = declare(self, "speed", 1, "cells per forward move; a forward cmd_vel also sets it",
                        low=1, high=3, read_only=False)
        grid = load_map(map_file) if map_file else generate_map(width, height, obstacles, min_size, max_size, seed)
        self.world = World(grid, max_range, speed)
        self.step = 0
        self._timer_driven = step_rate > 0
        self._pending = None
        self.add_on_set_parameters_callback(self._on_parameters)

        self.range_publisher = publisher(self, "range")
        self.odom_publisher = publisher(self, "odom")
        self.collision_publisher = publisher(self, "collision")
        self.map_publisher = publisher(self, "map")
        subscription(self, "cmd_vel", self._on_command)
        service(self, "reset", self._on_reset)
        if self._timer_driven:
            self.create_timer(1.0 / step_rate, self._on_tick)
        self.map_publisher.publish(self._map_message())
        self._publish_state()
        self.get_logger().info(f"{grid.width} x {grid.height} map, start {grid.start}, "
                               f"{'lockstep' if step_rate == 0 else f'{step_rate} steps/s'}")

    def _on_parameters(self, parameters) -> SetParametersResult:
        """Only ``speed`` is writable (its range is checked by its descriptor); the others are read-only."""
        for parameter in parameters:
            if parameter.name == "speed":
                self.world.set_speed(parameter.value)
        return SetParametersResult(successful=True)

    def _on_command(self, twist) -> None:
        try:
            command = decode_twist((twist.linear.x, twist.linear.y, twist.linear.z),
                                   (twist.angular.x, twist.angular.y, twist.angular.z), self.cell_size)
        except CommandError as error:
            self.get_logger().error(f"rejected: {error}")
            return
        if self.world.crashed:
            self.get_logger().warning("ignored cmd_vel: the run ended in a collision; call reset")
            return
        if self._timer_driven:
            self._pending = command
        else:
            self._apply(command)

    def _on_tick(self) -> None:
        if self._pending is not None and not self.world.crashed:
            command, self._pending = self._pending, None
            self._apply(command)

    def _apply(self, command) -> None:
        if command.action == Action.FORWARD:
            self.world.set_speed(command.speed)
        result = self.world.step(command.action)
        self.step += 1
        if result.collided:
            event = CollisionEvent(step=self.step, x=result.pose.x, y=result.pose.y,
                                   heading=result.pose.heading, speed=self.world.speed)
            event.stamp.sec, event.stamp.nanosec = step_stamp(self.step)
            self.collision_publisher.publish(event)
            self.get_logger().info(f"collision at step {self.step}: ({result.pose.x}, {result.pose.y}), "
                                   f"heading {result.pose.heading}, speed {self.world.speed}")
        else:
            self._publish_state()

    def _on_reset(self, request, response):
        self.world.reset()
        self._pending = None
        self.step += 1
        self._publish_state()
        response.success, response.message = True, f"reset to the start at step {self.step}"
        return response

    def _publish_state(self) -> None:
        """The reading and odometry of the current step, both with its simulated stamp."""
        sec, nanosec = step_stamp(self.step)
        pose, cell = self.world.pose, self.cell_size
        reading = Range(radiation_type=Range.INFRARED, field_of_view=0.01, min_range=cell,
                        max_range=self.world.max_range * cell, range=self.world.reading() * cell)
        reading.header.frame_id = RANGE_FRAME
        reading.header.stamp.sec, reading.header.stamp.nanosec = sec, nanosec
        odom = Odometry(child_frame_id=BODY_FRAME)
        odom.header.frame_id = MAP_FRAME
        odom.header.stamp = reading.header.stamp
        odom.pose.pose.position.x, odom.pose.pose.position.y = (pose.x + 0.5) * cell, (pose.y + 0.5) * cell
        yaw = pose.heading * math.pi / 4
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        odom.twist.twist.linear.x = self.world.speed * cell
        self.range_publisher.publish(reading)
        self.odom_publisher.publish(odom)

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
