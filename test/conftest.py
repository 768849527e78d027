import textwrap

import pytest

import ros_processes
from ros_processes import join_domain, ros_environment
from uav_grid_sim.grid import parse_map


def pytest_sessionfinish(session):
    ros_processes.stop_cli_daemons()


@pytest.fixture(autouse=True)
def marked_as_it_runs(request):
    """Lets ``ros_processes.ros_environment`` refuse a test that reaches DDS without the ``ros`` marker, and stops
    every node process the test (or its own fixtures) started and left running."""
    ros_processes.running_test = request.node
    before = len(ros_processes.STARTED)        # a module's shared nodes were started before: they are its fixture's
    yield
    ros_processes.running_test = None
    for process in ros_processes.STARTED[before:]:    # a node a failed test left would act on the next tests' graph
        process.stop()
    del ros_processes.STARTED[before:]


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
    from uav_collision_common.delivery import use_prompt_heartbeats
    use_prompt_heartbeats()      # as every node does: else this process's writers resend a lost message after 3 s
    environment = ros_environment(tmp_path / "log")
    join_domain(environment)
    rclpy.init()
    node = rclpy.create_node("test_probe")
    yield environment, node
    node.destroy_node()
    rclpy.shutdown()


class ThreeNodes:
    """grid_sim, learner and random_walk as processes on a test's DDS domain, the learner's checkpoint in the
    test's folder; ``stop`` ends them controller first and returns their exit codes."""

    def __init__(self, environment: dict, checkpoint, sim=(), learner=(), walker=()):
        from ros_processes import NodeProcess
        self.sim = NodeProcess("grid_sim", environment, *sim)
        self.learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={checkpoint}", *learner)
        self.walker = NodeProcess("random_walk", environment, *walker)

    def stop(self) -> list:
        return [process.stop() for process in (self.walker, self.learner, self.sim)]


@pytest.fixture
def three_nodes(tmp_path, domain_node):
    """Starts ``ThreeNodes`` with the given ROS arguments (``sim``, ``learner``, ``walker``); whatever a test left
    running is stopped after it."""
    started = []

    def start(**arguments) -> ThreeNodes:
        started.append(ThreeNodes(domain_node[0], tmp_path / "checkpoint", **arguments))
        return started[-1]

    yield start
    for nodes in started:
        nodes.stop()
