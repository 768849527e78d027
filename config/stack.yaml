# Parameters of the whole stack, one section per node (see docs/nodes.md). The keys match the node in any
# namespace (/**/), so the file still applies under `__ns:=/uav1` or `ros2 launch ... namespace:=/uav1`.
# use_sim_time is true in every node without being set here: the stack's one clock is grid_sim's /clock (step k
# is k * 0.1 s), and false is refused. Settings are per node, not under a /** key: a /** section here would come
# before the command line's -p overrides and outrank them.
/**/grid_sim:
  ros__parameters:
    seed: 0
    width: 25
    height: 25
    obstacle_count: 8
    min_size: 1
    max_size: 4
    max_range: 20
    cell_size: 1.0
    step_rate: 0.0        # lockstep
    use_stamped: false
/**/learner:
  ros__parameters:
    seed: 0
    max_range: 20
    cell_size: 1.0
    checkpoint_dir: learner_checkpoint
/**/random_walk:
  ros__parameters:
    seed: 0
    cell_size: 1.0
    veto_timeout: 1.0
    world_timeout: 5.0    # no reading for this long after a command: the simulator restarted
    use_stamped: false
/**/rerun_viz:
  ros__parameters:
    cell_size: 1.0
/**/safety_filter:
  ros__parameters:
    cell_size: 1.0
    use_stamped: false
