# The paper's future work as one world, for `stack --params-file config/dynamic.yaml` and
# `ros2 launch uav_collision_learning learning.launch.py params_file:=.../config/dynamic.yaml`: four movers (one
# of each kind in turn), three range sensors (45 degrees right, forward, 45 degrees left) and noisy readings.
# The sensors must be the same in grid_sim, learner and rerun_viz: the learner's events and rerun_viz's rays
# follow them. Everything else as in stack.yaml.
/**/grid_sim:
  ros__parameters:
    seed: 0
    width: 25
    height: 25
    obstacle_count: 8
    min_size: 1
    max_size: 4
    mover_count: 4
    mover_kinds: random,patrol,bounce
    max_range: 20
    sensors: "-45,0,45"
    noise_sigma: 0.5
    dropout: 0.02
    spurious: 0.01
    cell_size: 1.0
    step_rate: 0.0        # lockstep
    use_stamped: false
/**/learner:
  ros__parameters:
    seed: 0
    max_range: 20
    sensors: "-45,0,45"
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
    max_range: 20
    sensors: "-45,0,45"
/**/safety_filter:
  ros__parameters:
    cell_size: 1.0
    use_stamped: false
