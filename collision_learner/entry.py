"""``experiment``'s entry point, light on purpose: the processes its pool and manager spawn run this script
again as their main module before anything else.

A terminal's Ctrl-C reaches the whole process group. A spawned process ignores it from its first line (the
experiment ends its pool and manager itself when it is interrupted); one that came in the middle of start-up
killed a worker with a traceback of its own, or left the experiment a broken pipe. In the experiment's own
process, a Ctrl-C while torch still imports is one line."""

import multiprocessing
import signal
import sys

if multiprocessing.current_process().name != "MainProcess":
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def experiment() -> int:
    try:
        from collision_learner.experiment import main
        return main()
    except KeyboardInterrupt:
        print("\nexperiment: interrupted", file=sys.stderr)
        return 130
