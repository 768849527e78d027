"""``stack``: grid_sim, learner and random_walk as three processes, until N iterations or Ctrl-C.

Prints the progress from ``learner/status``; at the end asks the learner to save its checkpoint (model
and memory) and prints the best metrics next to the paper's Table I.
"""

import argparse
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_package_share_directory
from std_srvs.srv import Trigger
from uav_collision_msgs.msg import LearnerStatus

from collision_learner.report import table_one, table_one_markdown
from uav_grid_sim.motion import SPEEDS

PACKAGE = "uav_collision_learning"
NODES = ("grid_sim", "learner", "random_walk")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="stack", description=__doc__,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--iterations", type=int, default=50,
                        help="stop after this many iterations (one collision learnt at each speed)")
    parser.add_argument("--params-file", default="",
                        help="ROS parameters file for the three nodes (default: the package's config/stack.yaml)")
    parser.add_argument("--checkpoint-dir", default="learner_checkpoint",
                        help="where the learner saves model.pt and memory.npz at the end")
    return parser


def start_nodes(params_file: str, checkpoint_dir: str) -> list:
    executables = Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE
    processes = []
    for name in NODES:
        arguments = ["--ros-args", "--params-file", params_file]
        if name == "learner":
            arguments += ["-p", f"checkpoint_dir:={checkpoint_dir}"]
        processes.append(subprocess.Popen([str(executables / name), *arguments]))
    return processes


def stop_nodes(processes: list) -> None:
    """The controller first, so no step is in flight while the learner and the simulator shut down."""
    *others, controller = processes
    for group in ([controller], others):
        for process in group:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in group:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()


def main(argv=None) -> int:
    parser = build_parser()
    arguments = parser.parse_args(argv)
    if arguments.iterations < 1:
        parser.error(f"argument --iterations: expected a positive integer, got {arguments.iterations}")
    try:
        params_file = arguments.params_file or str(Path(get_package_share_directory(PACKAGE)) / "config" / "stack.yaml")
    except PackageNotFoundError:
        parser.error(f"the ROS package {PACKAGE} is not installed here: source colcon_ws/install/setup.bash")
    if not Path(params_file).is_file():
        parser.error(f"argument --params-file: no such file {params_file!r}")
    rclpy.init()
    node = rclpy.create_node("stack_monitor")
    started, records = time.monotonic(), []

    def on_status(status: LearnerStatus) -> None:
        """Each training phase ends with a gathering status for its collision count: one record each."""
        if status.collisions <= len(records) or status.phase != LearnerStatus.PHASE_GATHERING:
            return
        records.append({"iteration": status.iteration, "metrics": {
            "precision": status.precision, "recall": status.recall, "accuracy": status.accuracy,
            "misclassified": status.misclassified}})
        print(f"iteration {status.iteration:3d}  collisions {status.collisions:4d}  memory "
              f"{status.safe_events} safe / {status.collision_events} collision  accuracy "
              f"{100 * status.accuracy:.2f}%  misclassified {status.misclassified}  "
              f"({time.monotonic() - started:.0f} s)", flush=True)

    node.create_subscription(LearnerStatus, "learner/status", on_status, 10)
    save_client = node.create_client(Trigger, "learner/save")
    processes = start_nodes(params_file, arguments.checkpoint_dir)
    target = arguments.iterations * len(SPEEDS)
    try:
        while True:
            rclpy.spin_once(node, timeout_sec=0.1)
            if any(p.poll() is not None for p in processes):
                print("stack: a node exited; stopping", file=sys.stderr)
                return 1
            if len(records) >= target:
                break
        if save_client.wait_for_service(timeout_sec=5):
            future = save_client.call_async(Trigger.Request())
            rclpy.spin_until_future_complete(node, future, timeout_sec=30)
            if future.result() is not None:
                print(future.result().message)
    except KeyboardInterrupt:
        print("\nstack: interrupted", file=sys.stderr)
    finally:
        stop_nodes(processes)
        node.destroy_node()
        rclpy.try_shutdown()
    if records:
        final = records[-1]["metrics"]
        print(f"\nafter iteration {records[-1]['iteration']}: precision {100 * final['precision']:.2f}%, recall "
              f"{100 * final['recall']:.2f}%, accuracy {100 * final['accuracy']:.2f}%, "
              f"{final['misclassified']} events of the all-events test set misclassified\n")
        iterations = min(arguments.iterations, 50)
        print(table_one_markdown(table_one([{"collisions": records}], iterations), iterations))
    return 0


if __name__ == "__main__":
    sys.exit(main())
