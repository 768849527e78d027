import textwrap

import pytest

from ros_processes import join_domain, ros_environment
from uav_grid_sim.grid import parse_map


@pytest.fixture
def box_map():
    """A 7 x 5 room whose only obstacles are the border; the UAV starts at (1, 1) facing east."""
    return parse_map(textwrap.dedent("""\
        .......
        .......
        .......
        .S.....
        .......
    """))


@pytest.fixture
def domain_node(tmp_path):
    """A DDS domain of this test's own, joined by this process: (the environment its nodes start with, the
    test's rclpy node). The node is destroyed and rclpy shut down after the test has stopped its nodes."""
    rclpy = pytest.importorskip("rclpy")
    environment = ros_environment(tmp_path / "log")
    join_domain(environment)
    rclpy.init()
    node = rclpy.create_node("test_probe")
    yield environment, node
    node.destroy_node()
    rclpy.shutdown()
