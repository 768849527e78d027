"""Entry points of the learning's executables: Ctrl-C and SIGTERM caught before anything heavy loads
(``uav_collision_common.stop_signals``)."""

from functools import partial

from uav_collision_common.stop_signals import run

learner = partial(run, "collision_learner.ros.learner_node")
lifecycle_manager = partial(run, "collision_learner.ros.lifecycle_manager_node")
random_walk = partial(run, "collision_learner.ros.random_walk_node")
rerun_viz = partial(run, "collision_learner.ros.rerun_viz_node")
record = partial(run, "collision_learner.ros.record_node")
safety_filter = partial(run, "collision_learner.ros.safety_filter_node")
teleop_key = partial(run, "collision_learner.ros.teleop_key_node")
stack = partial(run, "collision_learner.ros.stack")
