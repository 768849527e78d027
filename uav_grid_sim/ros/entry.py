"""grid_sim's entry point: Ctrl-C and SIGTERM caught before anything heavy loads
(``uav_collision_common.stop_signals``)."""

from uav_collision_common.stop_signals import run


def grid_sim() -> int:
    return run("uav_grid_sim.ros.sim_node")
