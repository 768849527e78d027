"""Entry points of the learning's executables: see ``uav_grid_sim.ros.entry``."""

from uav_grid_sim.ros.entry import run


def learner() -> int:
    return run("collision_learner.ros.learner_node")


def random_walk() -> int:
    return run("collision_learner.ros.random_walk_node")


def rerun_viz() -> int:
    return run("collision_learner.ros.rerun_viz_node")


def record() -> int:
    return run("collision_learner.ros.record_node")


def safety_filter() -> int:
    return run("collision_learner.ros.safety_filter_node")


def teleop_key() -> int:
    return run("collision_learner.ros.teleop_key_node")


def stack() -> int:
    return run("collision_learner.ros.stack")
