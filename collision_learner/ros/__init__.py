"""ROS 2 adapters of the learning: the learner, controller, viewer and recorder nodes, the ``stack``
command, and recorded bags."""
