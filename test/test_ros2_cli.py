"""The stack through the real ``ros2`` command line, as a ROS user would drive it: interfaces, parameters,
services and topics of running nodes (separate processes over DDS)."""

import re
import signal
import subprocess
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from ros_processes import NodeProcess, ros2_cli, ros_environment  # noqa: E402

pytestmark = pytest.mark.ros

MESSAGES = ("uav_collision_msgs/msg/CollisionEvent", "uav_collision_msgs/msg/SafetyVeto",
            "uav_collision_msgs/msg/LearnerStatus")
# node: (a parameter it reads only at start, a parameter that takes effect at run time and a value for it)
PARAMETERS = {
    "grid_sim": ("width", ("speed", "2")),
    "learner": ("hidden_size", ("risk", "0.7")),
    "random_walk": ("seed", ("veto_timeout", "0.5")),
    "rerun_viz": ("save", None),
    "safety_filter": ("cell_size", None),
    "record": ("path", None),
}


def ros2(environment, *arguments, timeout=60) -> str:
    run = subprocess.run([ros2_cli(), *arguments], env=environment, capture_output=True, text=True, timeout=timeout)
    assert run.returncode == 0, f"ros2 {' '.join(arguments)}:\n{run.stdout}{run.stderr}"
    return run.stdout + run.stderr       # "ros2 param set" says on stderr that it failed, and exits 0


def wait_until_listed(environment, *names: str) -> None:
    """``ros2 node list`` until it lists every node in ``names``: the command line's graph (its daemon's, or its
    own) may not have discovered a node just started, though the test's own node has."""
    listed = ""
    for _ in range(20):
        listed = ros2(environment, "node", "list")
        if all(f"/{name}" in listed.split() for name in names):
            return
        time.sleep(0.5)
    raise AssertionError(f"ros2 node list does not list all of {names}: it said {listed!r}")


@pytest.fixture(scope="module")
def nodes(tmp_path_factory):
    ros2_cli()
    folder = tmp_path_factory.mktemp("cli")
    environment = ros_environment(folder / "log")
    started = {"grid_sim": NodeProcess("grid_sim", environment),
               "learner": NodeProcess("learner", environment, "-p", f"checkpoint_dir:={folder / 'checkpoint'}"),
               # a controller whose commands go nowhere, and which never starts a run of its own
               "random_walk": NodeProcess("random_walk", environment, "-r", "cmd_vel:=cmd_vel_unused",
                                          "-p", "world_timeout:=3600.0"),
               "rerun_viz": NodeProcess("rerun_viz", environment, "-p", f"save:={folder / 'run.rrd'}"),
               "safety_filter": NodeProcess("safety_filter", environment),
               "record": NodeProcess("record", environment, "-p", f"path:={folder / 'bag'}")}
    try:
        wait_until_listed(environment, *started)
        yield environment, folder
    finally:
        codes = {name: process.stop() for name, process in started.items()}
        subprocess.run([ros2_cli(), "daemon", "stop"], env=environment, capture_output=True, timeout=30)
    assert codes == dict.fromkeys(started, 0), {name: started[name].output() for name in started}


def test_ros2_interface_show_gives_every_message_with_its_header(nodes):
    environment, _ = nodes
    for message in MESSAGES:
        assert "std_msgs/Header header" in ros2(environment, "interface", "show", message)
    reset = ros2(environment, "interface", "show", "uav_collision_msgs/srv/Reset")
    assert reset.index("---") < reset.index("uint64 step")


def describe(environment, node: str) -> dict:
    """{parameter: its block of ``ros2 param describe``} for every parameter of ``node``."""
    names = [line.strip() for line in ros2(environment, "param", "list", f"/{node}").splitlines()
             if line.strip() and not line.startswith("/")]
    text = ros2(environment, "param", "describe", f"/{node}", *names)
    blocks = re.split(r"^Parameter name: ", text, flags=re.MULTILINE)[1:]
    return {block.split("\n", 1)[0].strip(): block for block in blocks}


@pytest.mark.parametrize("node", PARAMETERS)
def test_every_parameter_is_described_ranged_and_refuses_a_change_it_would_ignore(nodes, node):
    environment, _ = nodes
    read_only, runtime = PARAMETERS[node]
    blocks = describe(environment, node)
    ours = {name: block for name, block in blocks.items()
            if name not in ("use_sim_time", "start_type_description_service")}     # rclpy's own
    assert read_only in ours
    for name, block in ours.items():
        assert re.search(r"Description: \S", block), f"{node}.{name} has no description:\n{block}"
        if re.search(r"Type: (integer|double)", block):
            assert "Min value" in block, f"{node}.{name} is a number without a range:\n{block}"
    assert "Read only: true" in ours[read_only]
    refused = ros2(environment, "param", "set", f"/{node}", read_only, "1")
    assert "Setting parameter failed" in refused and "read-only" in refused, refused
    if runtime is not None:
        name, value = runtime
        assert "Read only: true" not in ours[name]
        assert "Set parameter successful" in ros2(environment, "param", "set", f"/{node}", name, value)
        assert value in ros2(environment, "param", "get", f"/{node}", name)


def test_ros2_service_call_of_reset_retrain_and_save(nodes):
    environment, folder = nodes
    reset = ros2(environment, "service", "call", "/reset", "uav_collision_msgs/srv/Reset")
    assert re.search(r"success=True, message='reset to the start at step \d+', step=\d+", reset), reset
    retrain = ros2(environment, "service", "call", "/learner/retrain", "std_srvs/srv/Trigger")
    assert "memory is empty: nothing to train on" in retrain, retrain
    save = ros2(environment, "service", "call", "/learner/save", "std_srvs/srv/Trigger")
    assert "saved model.pt and memory.npz" in save and (folder / "checkpoint" / "memory.npz").is_file(), save


def echo_once(environment, topic: str) -> str:
    """``ros2 topic echo --once`` of a topic grid_sim publishes on each step: resets until one arrives."""
    echo = subprocess.Popen([ros2_cli(), "topic", "echo", "--once", topic], env=environment,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for _ in range(10):
            ros2(environment, "service", "call", "/reset", "uav_collision_msgs/srv/Reset")
            try:
                return echo.communicate(timeout=3)[0]
            except subprocess.TimeoutExpired:
                continue
        raise AssertionError(f"ros2 topic echo --once {topic} got nothing in 10 resets")
    finally:
        echo.kill()
        echo.wait()


def test_ros2_topic_echo_and_hz_of_the_sensor_topics(nodes):
    environment, _ = nodes
    reading = echo_once(environment, "/range")
    assert "frame_id: range_sensor" in reading and re.search(r"\brange: \d", reading), reading
    odom = echo_once(environment, "/odom")
    assert "frame_id: odom" in odom and "child_frame_id: base_link" in odom, odom
    clock = echo_once(environment, "/clock")
    assert re.search(r"clock:\s+sec: \d+\s+nanosec: \d+", clock), clock
    static = ros2(environment, "topic", "echo", "--once", "/tf_static")     # it adapts to the latched publisher
    assert "child_frame_id: odom" in static and "child_frame_id: range_sensor" in static, static
    ros2(environment, "param", "set", "/grid_sim", "step_rate", "5.0")
    try:
        hz = subprocess.Popen([ros2_cli(), "topic", "hz", "/range"], env=environment, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, start_new_session=True)
        try:   # long enough that a tick caught up late at either end of the window barely moves its average
            output, _ = hz.communicate(timeout=11)
        except subprocess.TimeoutExpired:
            hz.send_signal(signal.SIGINT)
            output, _ = hz.communicate(timeout=10)
    finally:
        ros2(environment, "param", "set", "/grid_sim", "step_rate", "0.0")
    rates = [float(rate) for rate in re.findall(r"average rate: ([\d.]+)", output)]
    assert rates and 4.5 < rates[-1] < 5.5, output       # a step-rate simulator streams even with no command


def test_a_risk_out_of_its_open_range_is_refused_at_run_time_as_at_start(nodes):
    environment, _ = nodes
    before = ros2(environment, "param", "get", "/learner", "risk")
    refused = ros2(environment, "param", "set", "/learner", "risk", "1.0")
    assert "Setting parameter failed" in refused and "risk must be a number above 0 and below 1" in refused
    assert ros2(environment, "param", "get", "/learner", "risk") == before
