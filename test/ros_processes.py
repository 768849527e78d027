"""Starting real nodes as separate processes on a private DDS domain, and listening to them."""

import math
import os
import random
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = ROOT / "colcon_ws" / "install" / "uav_collision_learning" / "lib" / "uav_collision_learning"


def require(present: bool, reason: str) -> None:
    """A tool a test needs: where it is missing the test is skipped with one line, except in CI, which must
    run every test and fails instead."""
    if present:
        return
    if os.environ.get("CI"):
        pytest.fail(f"{reason}; CI must not skip this test")
    pytest.skip(reason)


def ros2_cli() -> str:
    """The real ``ros2`` command (with launch)."""
    import importlib.util
    import shutil
    command = shutil.which("ros2")
    require(command is not None and importlib.util.find_spec("launch_ros") is not None,
            "the ros2 command line and launch are not installed: source a full ROS 2 install, or run "
            "bash scripts/setup.sh with ../shared/ros2cli beside the project")
    return command


# The test running now (conftest.py sets it): a test that reaches DDS must be marked ``ros``, so that the fast lane,
# which leaves those out, never waits on DDS.
running_test = None


def ros_environment(log_dir: Path) -> dict:
    """This process's environment on a domain of its own, logs in ``log_dir``, discovery on loopback."""
    if running_test is not None and running_test.get_closest_marker("ros") is None:
        pytest.fail(f"{running_test.nodeid} starts nodes or joins a DDS domain: mark it @pytest.mark.ros")
    if "uav_collision_msgs" not in os.environ.get("AMENT_PREFIX_PATH", ""):
        pytest.fail("run the tests through scripts/ros-env (see the README): the ROS workspace is not sourced")
    # PYTHONFAULTHANDLER: a process aborted (SIGABRT) for hanging prints where each of its threads was
    environment = dict(os.environ, ROS_LOG_DIR=str(log_dir), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                       PYTHONFAULTHANDLER="1")
    environment.setdefault("ROS_DOMAIN_ID", str(private_domain()))
    DOMAINS_USED.add(environment["ROS_DOMAIN_ID"])
    return environment


DOMAINS_USED = set()


def stop_cli_daemons() -> None:
    """The ``ros2`` command line's daemon, which ``ros2 topic`` and ``ros2 lifecycle`` start on a domain and leave
    running after the session: stopped on each domain this session used."""
    import shutil
    command = shutil.which("ros2")
    for domain in DOMAINS_USED if command is not None else ():
        subprocess.run([command, "daemon", "stop"], env=dict(os.environ, ROS_DOMAIN_ID=domain,
                                                             ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
                       capture_output=True, timeout=30)


def private_domain() -> int:
    """1..100: one per test session, and under pytest-xdist one per worker of it, never two workers on one."""
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker is None:
        return random.Random(os.getpid()).randint(1, 100)
    first = random.Random(os.environ["PYTEST_XDIST_TESTRUNUID"]).randint(0, 99)
    return 1 + (first + int(worker.removeprefix("gw"))) % 100


def join_domain(environment: dict) -> None:
    """This test process, about to rclpy.init(), joins the nodes' private domain (and logs with theirs)."""
    os.environ.update({k: environment[k] for k in ("ROS_DOMAIN_ID", "ROS_LOG_DIR", "ROS_AUTOMATIC_DISCOVERY_RANGE")})


STARTED = []          # every NodeProcess of the running test: conftest stops those still running after it


class NodeProcess:
    """An executable from the workspace install (where `ros2 run` finds it), stopped with SIGINT."""

    def __init__(self, executable: str, environment: dict, *ros_arguments: str, options=(), prefix=()):
        """``options`` go before the ROS arguments (the ``stack`` command's own); ``prefix`` before the
        executable (``hosts.in_host``: into a network namespace)."""
        self.path = EXECUTABLES / executable
        command = [*prefix, str(self.path), *options] + (["--ros-args", *ros_arguments] if ros_arguments else [])
        self.process = subprocess.Popen(command, env=environment, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        STARTED.append(self)

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line.rstrip())

    def output(self) -> str:
        return "\n".join(self.lines)

    def wait_for_output(self, text: str, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(text in line for line in self.lines):
                return
            time.sleep(0.02)
        raise AssertionError(f"{self.path.name} did not print {text!r} in {timeout} s; it printed:\n{self.output()}")

    def wait(self, timeout: float = 15.0) -> int:
        """The exit code of a process expected to end by itself; one that does not is stopped, so that it cannot
        act on the later tests' graph (a learner left running once sank 40 of them)."""
        try:
            code = self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            raise AssertionError(f"{self.path.name} did not end by itself in {timeout} s (stopped now); it printed:\n"
                                 f"{self.output()}") from None
        self._reader.join(timeout=2)
        return code

    def stop(self) -> int:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._reader.join(timeout=2)
        return self.process.returncode


def range_reading(cells: int, heading: int, step: int, max_cells: int = 20):
    """A sensor_msgs/Range as grid_sim publishes it for a reading of ``cells`` along ``heading`` at ``step``."""
    from sensor_msgs.msg import Range

    from uav_grid_sim.wire import range_limits, range_metres, step_stamp
    min_range, max_range = range_limits(heading, 1.0, max_cells)
    reading = Range(range=range_metres(cells, heading, 1.0, max_cells), min_range=min_range, max_range=max_range)
    reading.header.stamp.sec, reading.header.stamp.nanosec = step_stamp(step)
    return reading


def odometry(pose, stamp, cell_size: float = 1.0):
    """A nav_msgs/Odometry as grid_sim publishes it for ``pose`` (a cell and a heading), stamped ``stamp``."""
    from nav_msgs.msg import Odometry
    odom = Odometry()
    odom.header.stamp = stamp
    odom.pose.pose.position.x, odom.pose.pose.position.y = (pose.x + 0.5) * cell_size, (pose.y + 0.5) * cell_size
    yaw = pose.heading * math.pi / 4
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return odom


def assert_nothing_lost(before: dict, after: dict) -> None:
    """Every event of checkpoint ``before`` is in ``after``, with a label at least as adverse."""
    from collision_learner.core.checkpoint import events_lost
    lost = events_lost(before, after)
    assert not lost, f"{len(lost)} events were lost or weakened, e.g. {lost[:5]}"


def spin_until(node, condition, timeout: float = 20.0) -> bool:
    """Spins ``node`` until ``condition()`` holds or ``timeout`` seconds pass; returns ``condition()``."""
    import rclpy
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.005)
    return condition()


def call_service(node, client, request, attempts: int = 5, reply_timeout: float = 2.0):
    """The reply to ``request``, asked again when none comes: a server that has not yet discovered this new
    client's reply reader drops its reply after 100 ms (rmw_fastrtps; ros2/ros2#1253), more often under load."""
    assert client.wait_for_service(timeout_sec=10), f"no {client.srv_name} service"
    for _ in range(attempts):
        future = client.call_async(request)
        if spin_until(node, future.done, reply_timeout):
            return future.result()
    raise AssertionError(f"no reply from {client.srv_name} to {attempts} requests")
