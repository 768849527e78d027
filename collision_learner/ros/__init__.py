"""The ROS 2 adapters of the learning: the learner, controller, filter, viewer and recorder nodes, `stack`, bags."""
