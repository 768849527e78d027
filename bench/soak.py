"""Soak benchmark (issue: Nothing lost): the full stack, as the README's main command starts it (grid_sim,
learner, random_walk and rerun_viz saving an .rrd), in lockstep for --steps steps.

Samples the resident memory (VmRSS) of each node every --sample-every steps, with the learner's event
memory size from ``learner/status``. The growth that counts is over the second half of the steps, once
the event memory grows slowly (it never quite stops: the walk still meets new events at 100,000 steps);
the event memory's own growth over that half is reported next to it. Also counts the ERROR lines and
tracebacks the nodes printed.

Run: scripts/ros-env .venv/bin/python bench/soak.py [--steps 100000]; writes
results/soak/<variant>/.
"""

import signal
import subprocess
import tempfile
import time
from pathlib import Path

import matplotlib
import rclpy
from harness import Report, at_least, bench_parser, parse_into_variant, save_and_report
from nav_msgs.msg import Odometry
from tqdm import tqdm
from uav_collision_msgs.msg import LearnerStatus


matplotlib.use("Agg")
from matplotlib import pyplot  # noqa: E402

NODES = ("grid_sim", "learner", "random_walk", "rerun_viz")


def node_pids(parent: int) -> dict:
    """{node name: pid} of the stack's children, by the executable they run."""
    pids = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == parent:
                name = Path((stat.parent / "cmdline").read_bytes().split(b"\0")[1].decode()).name
                pids[name] = int(stat.parent.name)
        except (OSError, IndexError):
            continue          # a process that just ended
    return pids


def resident_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise ValueError(f"no VmRSS for process {pid}")


def soak(steps: int, sample_every: int, folder: Path) -> dict:
    rclpy.init()
    node = rclpy.create_node("soak_probe")
    seen = {"steps": 0, "events": 0, "collisions": 0}

    def on_status(status: LearnerStatus) -> None:
        seen["events"], seen["collisions"] = status.safe_events + status.collision_events, status.collisions

    node.create_subscription(Odometry, "odom", lambda odom: seen.__setitem__("steps", seen["steps"] + 1), 1000)
    node.create_subscription(LearnerStatus, "learner/status", on_status, 10)
    log = (folder / "stack.log").open("w")
    stack = subprocess.Popen(["stack", "--iterations", "100000", "--checkpoint-dir", str(folder / "checkpoint"),
                              "--rerun-save", str(folder / "run.rrd")], stdout=log, stderr=subprocess.STDOUT)
    samples, started = [], time.monotonic()
    try:
        while len(node_pids(stack.pid)) < len(NODES) or seen["steps"] == 0:
            rclpy.spin_once(node, timeout_sec=0.1)
            if stack.poll() is not None:
                raise SystemExit(f"the stack exited with code {stack.returncode}; see {folder / 'stack.log'}")
        pids = node_pids(stack.pid)
        with tqdm(total=steps, unit="step", desc="soak") as progress:
            while seen["steps"] < steps:
                rclpy.spin_once(node, timeout_sec=0.1)
                progress.update(min(seen["steps"], steps) - progress.n)
                if not samples or seen["steps"] >= samples[-1]["step"] + sample_every:
                    samples.append({"step": seen["steps"], "seconds": round(time.monotonic() - started, 1),
                                    "events": seen["events"], "collisions": seen["collisions"],
                                    "rss_mib": {name: round(resident_mib(pids[name]), 1) for name in NODES}})
                if stack.poll() is not None:
                    raise SystemExit(f"the stack exited with code {stack.returncode}; see {folder / 'stack.log'}")
    finally:
        stack.send_signal(signal.SIGINT)
        stack.wait(timeout=60)
        log.close()
        node.destroy_node()
        rclpy.shutdown()
    output = (folder / "stack.log").read_text()
    half, last = next(s for s in samples if s["step"] >= steps // 2), samples[-1]
    return {"steps": seen["steps"], "seconds": round(time.monotonic() - started, 1),
            "collisions": last["collisions"], "events": last["events"], "half_step": half["step"],
            "event_growth_second_half": round(last["events"] / half["events"] - 1, 4),
            "growth_second_half": {name: round(last["rss_mib"][name] / half["rss_mib"][name] - 1, 4)
                                   for name in NODES},
            "error_lines": sum("[ERROR]" in line for line in output.splitlines()),
            "tracebacks": output.count("Traceback"), "samples": samples}


def plot(result: dict, path: Path) -> None:
    figure, (rss, events) = pyplot.subplots(2, 1, figsize=(8, 6), sharex=True)
    steps = [s["step"] for s in result["samples"]]
    for name in NODES:
        rss.plot(steps, [s["rss_mib"][name] for s in result["samples"]], label=name)
    rss.axvline(result["half_step"], color="grey", linestyle=":", label="second half: growth measured")
    rss.set_ylabel("resident memory (MiB)")
    rss.legend(fontsize="small")
    events.plot(steps, [s["events"] for s in result["samples"]], color="black")
    events.set_ylabel("events in memory")
    events.set_xlabel("lockstep steps")
    figure.suptitle(f"Soak: {result['steps']:,} steps of the full stack")
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def table(result: dict) -> str:
    lines = [f"{result['steps']:,} steps in {result['seconds']} s, {result['collisions']} collisions, "
             f"{result['events']} events in memory ({100 * result['event_growth_second_half']:+.1f}% in the second "
             f"half)", "", "| node | RSS at the start, MiB | at the end | over the second half |", "|---|---|---|---|"]
    for name in NODES:
        first, last = result["samples"][0]["rss_mib"][name], result["samples"][-1]["rss_mib"][name]
        lines.append(f"| {name} | {first:.1f} | {last:.1f} | {100 * result['growth_second_half'][name]:+.1f}% |")
    lines += ["", f"ERROR lines: {result['error_lines']}, tracebacks: {result['tracebacks']}"]
    return "\n".join(lines) + "\n"


def headline(result: dict) -> str:
    growth = max(result["growth_second_half"].values())
    return (f"{result['steps']:,} steps: at most {100 * growth:+.1f}% resident memory over the second half, "
            f"{result['error_lines']} ERROR lines")


REPORT = Report(table=table, headline=headline, figure=plot)


def main() -> None:
    parser = bench_parser(__doc__)
    parser.add_argument("--steps", type=at_least(1), default=100_000)
    parser.add_argument("--sample-every", type=at_least(1), default=2_000)
    arguments, variant = parse_into_variant(parser, "soak", ("steps", "sample_every"), REPORT)
    with tempfile.TemporaryDirectory() as folder:
        result = soak(arguments.steps, arguments.sample_every, Path(folder))
    save_and_report(variant, result, REPORT)
    print(variant.table.read_text())


if __name__ == "__main__":
    main()
