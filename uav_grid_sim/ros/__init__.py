"""The world's ROS room: the ``grid_sim`` node (``sim_node``), its entry point and the wire format of its
messages (``wire``). What every node shares is in the ``uav_collision_common`` package."""
