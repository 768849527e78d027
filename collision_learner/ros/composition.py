"""``stack --composed``: grid_sim, learner and random_walk as nodes of the stack's own process, on its one
events executor (ROS 2's manual composition, in Python).

Each node gets the command line its own process would get (``Node(cli_args=...)``), so its parameters,
remappings and namespace are the same, and so is what it learns. In lockstep every step makes three hops
(reading, veto, command); here they stay in one process, which is most of what separate processes cost
(docs/design-notes.md). The price: one node's crash ends the others.
"""

import importlib

import torch
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException

from uav_collision_common.delivery import deliver_what_was_sent
from uav_collision_common.node_runner import bring_up, rcl_reason

NODE_CLASSES = {"grid_sim": ("uav_grid_sim.ros.sim_node", "GridSimNode"),
                "learner": ("collision_learner.ros.learner_node", "LearnerNode"),
                "random_walk": ("collision_learner.ros.random_walk_node", "RandomWalkNode")}


class Composition:
    def __init__(self, executor):
        torch.set_num_threads(1)      # as the learner's own process does: idle OpenMP workers would spin
        self.executor, self.nodes = executor, []

    def add(self, name: str, arguments: list):
        """The node ``name`` with ``arguments`` (the ROS arguments of its process); a bad parameter raises
        ValueError or ParameterException, as it would stop its own process."""
        module, class_name = NODE_CLASSES[name]
        node = None
        try:
            node = getattr(importlib.import_module(module), class_name)(cli_args=["--ros-args", *arguments])
            bring_up(node)
        except (ValueError, ParameterException, RCLError) as error:   # MapError, CheckpointError are ValueErrors
            if node is not None:
                node.destroy_node()
            raise ValueError(f"{name}: {rcl_reason(error) if isinstance(error, RCLError) else error}") from None
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def exit_code(self) -> int:
        """Nonzero once a node stopped itself for a fault (as ``node_runner.run_node`` would exit with)."""
        return max((getattr(node, "exit_code", 0) for node in self.nodes), default=0)

    def stop(self) -> None:
        """The controller first, so no step is in flight while the others shut down; each once its subscribers have
        what it sent."""
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            deliver_what_was_sent(node)
            node.destroy_node()
        self.nodes.clear()
