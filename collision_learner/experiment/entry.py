"""``experiment``'s entry point, light on purpose: a Ctrl-C while torch and the rest still import is one line,
not a traceback. The processes of its pool run this script again as their main module, and
import nothing heavy from it either."""

import signal
import sys


def _import_main():
    """Imports the experiment with a Ctrl-C held until the import is done: one raised inside torch's or numpy's
    C start-up aborts the process or leaves numpy half-loaded, past any ``except``."""
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        from collision_learner.experiment.command import main
        return main
    pressed = []
    signal.signal(signal.SIGINT, lambda *_: pressed.append(True))
    try:
        from collision_learner.experiment.command import main
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if pressed:
        raise KeyboardInterrupt
    return main


def experiment() -> int:
    try:
        return _import_main()()
    except KeyboardInterrupt:
        print("\nexperiment: interrupted", file=sys.stderr)
        return 130
