"""The grid world of the paper: map, obstacles, range sensor, UAV motion and runs, in plain Python
(``grid``, ``motion``, ``sensor``, ``world``, ``runs``).

Adapters around it: ``uav_grid_sim.gym`` (the Gymnasium environment) and ``uav_grid_sim.ros`` (the
``grid_sim`` node and the wire format of its messages); only the latter imports ROS.

No imports here: every executable's entry point lives under this package and must catch Ctrl-C before numpy
or anything heavy loads (``uav_collision_common.stop_signals``)."""
