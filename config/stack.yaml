# Parameters of the whole stack, one section per node (see the README's tables).
grid_sim:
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
learner:
  ros__parameters:
    seed: 0
    max_range: 20
    cell_size: 1.0
    checkpoint_dir: learner_checkpoint
random_walk:
  ros__parameters:
    seed: 0
    cell_size: 1.0
    veto_timeout: 1.0
    world_timeout: 5.0    # no reading for this long after a command: the simulator restarted
rerun_viz:
  ros__parameters:
    cell_size: 1.0
