"""ROS 2 adapters of the world, and what every node of the stack shares: the interface table
(``interface``), the wire format of its messages (``wire``) and the node main loop (``node_main``)."""
