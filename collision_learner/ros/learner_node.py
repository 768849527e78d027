"""``learner``: the learner core behind ROS topics.

Subscribes ``range`` and ``odom`` (what the world did at each step) and ``collision``. For every reading it
publishes ``veto`` (uav_collision_msgs/SafetyVeto, with the reading's header and step); a forward move that
arrived safely (odom shows the UAV advanced ``speed`` cells) labels the previous event safe, a collision
labels it a collision and starts a training phase in a worker thread, after which the learner calls the
simulator's ``reset``. ``~/status`` reports phase, counts and test-set metrics. Services ``~/retrain`` and
``~/save`` (std_srvs/Trigger). The speed schedule 1 -> 2 -> 3 follows the collisions learnt, as in the
in-process loop.
"""

import sys
import threading
import time
from pathlib import Path

import torch
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from uav_collision_msgs.msg import LearnerStatus, SafetyVeto
from uav_collision_msgs.srv import Reset

from collision_learner.checkpoint import FILE_NAME, move_aside
from collision_learner.learner import LearnerCore
from collision_learner.model import ModelConfig
from collision_learner.training import TrainingConfig
from uav_grid_sim.motion import SPEEDS, Pose
from uav_grid_sim.ros.node_main import (client, declare, publisher, request_stop, run_node, service, steady_timer,
                                        subscription)
from uav_grid_sim.ros.wire import StepHalves, cells_of, message_step, pose_of

RESET_RETRY_SECONDS = 2.0
LOST_STEPS = 10       # a collision this many steps after the last reading may be real: readings were lost


class LearnerNode(Node):
    def __init__(self):
        super().__init__("learner")
        model_defaults, training_defaults = ModelConfig(), TrainingConfig()
        model = ModelConfig(
            window_length=declare(self, "window_length", model_defaults.window_length, "readings per event (n)",
                                  low=1, high=20),
            max_range=declare(self, "max_range", model_defaults.max_range, "sensor range in cells", low=1, high=1000),
            hidden_size=declare(self, "hidden_size", model_defaults.hidden_size, "LSTM units", low=1, high=1024),
            threshold=declare(self, "threshold", model_defaults.threshold, (
                "collision probability at or above which forward is vetoed; takes effect at once"),
                low=0.0, high=1.0, read_only=False),
            input_scale=declare(self, "input_scale", model_defaults.input_scale, "cells per network input unit",
                                low=0.001, high=1000.0))
        training = TrainingConfig(
            learning_rate=declare(self, "learning_rate", training_defaults.learning_rate, "Adam learning rate",
                                  low=0.0, high=1.0),
            batch_size=declare(self, "batch_size", training_defaults.batch_size, "mini-batch size",
                               low=1, high=1_000_000),
            min_epochs=declare(self, "min_epochs", training_defaults.min_epochs, "epochs a phase trains at least",
                               low=0, high=100_000),
            min_steps=declare(self, "min_steps", training_defaults.min_steps,
                              "...or mini-batch steps, whichever first (0: epochs only)", low=0, high=10_000_000),
            max_epochs=declare(self, "max_epochs", training_defaults.max_epochs, "epochs a phase trains at most",
                               low=1, high=100_000),
            fit_margin=declare(self, "fit_margin", training_defaults.fit_margin,
                               "margin that counts memory as fitted", low=0.0, high=0.5),
            balance_classes=declare(self, "balance_classes", training_defaults.balance_classes,
                                    "weigh collisions by the safe/collision ratio of memory"),
            weight_decay=declare(self, "weight_decay", training_defaults.weight_decay,
                                 "decoupled weight decay (AdamW) per step, times the learning rate", low=0.0,
                                 high=1000.0))
        seed = declare(self, "seed", 0, "seed of the weight initialisation and batch order", low=0, high=2**31 - 1)
        veto_scope = declare(self, "veto_scope", "trained", (
            "events the veto judges while gathering: 'trained' (those the model was trained on) or 'known' (every "
            "event in memory, the paper's wording); others are explored"))
        self.iterations = declare(self, "iterations", 0, (
            "after this many iterations the learner stops resetting the world, so the run ends there (0: never)"),
            low=0, high=1_000_000, read_only=False)
        self.cell_size = declare(self, "cell_size", 1.0, "metres per cell, as in grid_sim", low=0.001, high=1000.0)
        self.checkpoint_dir = Path(declare(self, "checkpoint_dir", "learner_checkpoint", (
            "folder of checkpoint.pt (written after every training phase, resumed from at start) and of the "
            "model.pt and memory.npz that learner/save writes")))
        fresh = declare(self, "fresh", False, "start over: move an existing checkpoint.pt aside instead of resuming")

        self.core = LearnerCore(model, training, seed, veto_scope)
        resumed = self._resume(fresh)
        self._lock = threading.Lock()          # memory, window and model against the training thread
        self._training = self._after_collision = False
        self._worker = None
        self._halves = StepHalves()

        self.veto_publisher = publisher(self, "veto")
        self.status_publisher = publisher(self, "learner/status")
        subscription(self, "odom", self._on_odom, best_effort=True)
        subscription(self, "range", self._on_range, best_effort=True)
        subscription(self, "collision", self._on_collision)
        service(self, "learner/retrain", self._on_retrain)
        service(self, "learner/save", self._on_save)
        self.reset_client = client(self, "reset")
        self._reset_wanted, self._reset_sent = False, None      # sent: monotonic time, None if not yet
        steady_timer(self, 0.1, self._retry_reset)
        steady_timer(self, 0.5, self.publish_status)
        self.add_on_set_parameters_callback(self._on_parameters)
        self.publish_status()
        if resumed:      # the run it left may have ended in a collision that nobody will reset now
            self._reset_world()

    def _on_parameters(self, parameters) -> SetParametersResult:
        """``threshold`` and ``iterations`` take effect at once; the others are read-only."""
        for parameter in parameters:
            if parameter.name == "threshold":
                try:
                    with self._lock:
                        self.core.set_threshold(parameter.value)     # ModelConfig checks it, as at start
                except ValueError as error:
                    return SetParametersResult(successful=False, reason=str(error))
            elif parameter.name == "iterations":
                self.iterations = parameter.value
        return SetParametersResult(successful=True)

    def _resume(self, fresh: bool) -> bool:
        """Before any ROS entity exists: a checkpoint that cannot be read stops the node, never half-loaded."""
        if fresh:
            aside = move_aside(self.checkpoint_dir)
            if aside is not None:
                self.get_logger().info(f"fresh start: the previous checkpoint is now {aside}")
            return False
        if not self.core.resume(self.checkpoint_dir):
            return False
        self.get_logger().info(f"resumed from {self.checkpoint_dir / FILE_NAME}: {self.core.collisions} collisions "
                               f"learnt, {len(self.core.memory)} events in memory")
        return True

    def _reset_world(self) -> None:
        """Asks grid_sim for a reset now if it serves, or as soon as it does, and again every
        RESET_RETRY_SECONDS until it answers: a simulator killed and restarted meanwhile never gets a
        request sent to the one before it. Any thread."""
        self._reset_wanted, self._reset_sent = True, None
        if self.reset_client.service_is_ready():
            self._send_reset()

    def _send_reset(self) -> None:
        self._reset_sent = time.monotonic()
        self.reset_client.call_async(Reset.Request()).add_done_callback(self._on_reset_done)

    def _on_reset_done(self, future) -> None:
        self._reset_wanted = False

    def _retry_reset(self) -> None:
        if not self._reset_wanted or not self.reset_client.service_is_ready():
            return
        if self._reset_sent is None:
            self._send_reset()
        elif time.monotonic() - self._reset_sent > RESET_RETRY_SECONDS:
            self.get_logger().warning(f"no answer to reset in {RESET_RETRY_SECONDS} s: asking again")
            self._send_reset()

    def _on_odom(self, odom) -> None:
        for step in self._halves.add(message_step(odom), odometry=odom):
            self._on_step(*step)

    def _on_range(self, reading) -> None:
        for step in self._halves.add(message_step(reading), reading=reading):
            self._on_step(*step)

    def _on_step(self, step: int, reading, odom) -> None:
        with self._lock:
            speed = self.core.speed
            pose = pose_of(odom, self.cell_size)
            try:
                decision = self.core.observe(step, cells_of(reading, pose.heading, self.cell_size), pose,
                                             judging=not self._training)
            except ValueError as error:          # the step is not stored; the next one starts a new window
                self.get_logger().error(f"step {step} refused: {error}", throttle_duration_sec=5.0)
                decision = None
        answer = SafetyVeto(header=reading.header, step=step, veto=True,
                            collision_probability=float("nan"), known=False, speed=speed)
        if decision is not None:       # no answer yet (window filling, training) forbids forward: fail-safe
            answer.veto, answer.known = decision.veto, decision.known
            answer.collision_probability = decision.probability
        self.veto_publisher.publish(answer)

    def _on_collision(self, collision) -> None:
        """Learnt if it fits what the learner saw (the step after the last reading, the pose the UAV stayed at,
        the run's speed). One that cannot be learnt but may be real (a few steps after the last reading: lost
        readings) still resets the world so the run goes on; any other is ignored: a second publisher."""
        where = Pose(collision.x, collision.y, collision.heading)
        with self._lock:
            last_step = self.core.labeller.last_step
            learnt = not self._training and self.core.collided(collision.step, where, collision.speed) is not None
        if not learnt:
            if self._training or last_step is None or not last_step < collision.step <= last_step + LOST_STEPS:
                self.get_logger().warning(f"ignored a collision at step {collision.step} that does not fit what the "
                                          f"learner saw (last step {last_step})", throttle_duration_sec=5.0)
                return
            self.get_logger().warning(f"collision at step {collision.step} does not follow a known event; "
                                      f"not learnt, resetting the world", throttle_duration_sec=5.0)
            self._reset_world()
            return
        self.get_logger().info(f"collision {self.core.collisions + 1} at speed {collision.speed}: training")
        self._start_training(after_collision=True)

    def _start_training(self, after_collision: bool) -> None:
        """Train in a worker thread; the executor thread keeps answering readings and publishing status."""
        self._training, self._after_collision = True, after_collision
        self.publish_status()
        self._worker = threading.Thread(target=self._train, daemon=True)
        self._worker.start()

    def _train(self) -> None:
        """The worker thread. It ends the phase itself: the events executor has no guard conditions to hand
        the end back to the executor thread, and publishing and calling a service are thread-safe."""
        self.core.learn(self._after_collision, self._lock)
        with self._lock:
            try:
                self.core.save_checkpoint(self.checkpoint_dir)
            except OSError as error:     # what it learnt would be lost on a crash: stop, and say why
                self.get_logger().fatal(f"cannot write the checkpoint in {self.checkpoint_dir}: "
                                        f"{error.strerror or error}; stopping (the previous checkpoint is intact)")
                self.exit_code = 1
                request_stop()
                return
            self._training = False
        self.publish_status()
        if self._after_collision and not self._finished():
            self._reset_world()

    def _finished(self) -> bool:
        return bool(self.iterations) and self.core.collisions >= self.iterations * len(SPEEDS)

    def _on_retrain(self, request, response):
        if self._training or not len(self.core.memory):
            response.success = False
            response.message = "already training" if self._training else "memory is empty: nothing to train on"
            return response
        self._start_training(after_collision=False)
        response.success = True
        response.message = f"training on {len(self.core.memory)} events; learner/status reports the result"
        return response

    def destroy_node(self) -> None:
        if self._worker is not None:
            self._worker.join()          # a phase in flight finishes; its thread must not outlive rclpy
        super().destroy_node()

    def _on_save(self, request, response):
        with self._lock:
            self.core.export(self.checkpoint_dir)
        response.success, response.message = True, f"saved model.pt and memory.npz in {self.checkpoint_dir}"
        return response

    def publish_status(self) -> None:
        core = self.core
        with self._lock:
            report, metrics = core.last_report, core.metrics
            status = LearnerStatus(
                phase=LearnerStatus.PHASE_TRAINING if self._training else LearnerStatus.PHASE_GATHERING,
                iteration=core.iteration, collisions=core.collisions, speed=core.speed, finished=self._finished(),
                safe_events=core.memory.safe_count, collision_events=core.memory.collision_count,
                last_loss=report.loss if report else float("nan"),
                last_training_seconds=report.seconds if report else float("nan"))
            if metrics:
                status.precision, status.recall = metrics.precision, metrics.recall
                status.accuracy, status.misclassified = metrics.accuracy, metrics.misclassified
        status.header.stamp = self.get_clock().now().to_msg()
        self.status_publisher.publish(status)


def main(args=None) -> int:
    torch.set_num_threads(1)   # idle OpenMP workers spin; they would steal the cores the other nodes need
    return run_node("learner", LearnerNode, args)


if __name__ == "__main__":
    sys.exit(main())
