"""``experiment``'s entry point, light on purpose: a Ctrl-C while torch and the rest still import is one line,
not a traceback. The processes its pool and manager spawn run this script again as their main module, and
import nothing heavy from it either."""

import sys


def experiment() -> int:
    try:
        from collision_learner.experiment import main
        return main()
    except KeyboardInterrupt:
        print("\nexperiment: interrupted", file=sys.stderr)
        return 130
