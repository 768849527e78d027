"""``learner``: the self-learning core behind ROS topics.

Subscribes ``range`` and ``odom`` (what the world did at each step) and ``collision``. For every reading it
publishes ``veto`` (uav_collision_msgs/SafetyVeto, stamped with the reading's step); a forward move that
arrived safely (odom shows the UAV advanced ``speed`` cells) labels the previous event safe, a collision
labels it a collision and starts a training phase in a worker thread, after which the learner calls the
simulator's ``reset``. ``learner/status`` reports phase, counts and test-set metrics. Services
``learner/retrain`` and ``learner/save`` (std_srvs/Trigger). The speed schedule 1 -> 2 -> 3 follows the
collisions learnt, as in the in-process loop.
"""

import sys
import threading
import time
from pathlib import Path

import torch
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Range
from std_srvs.srv import Trigger
from uav_collision_msgs.msg import CollisionEvent, LearnerStatus, SafetyVeto

from collision_learner.checkpoint import FILE_NAME, move_aside, read_checkpoint, restore, write_checkpoint
from collision_learner.classifier import CollisionClassifier
from collision_learner.events import all_events, true_labels
from collision_learner.labelling import EventLabeller
from collision_learner.memory import EventMemory, save_memory
from collision_learner.metrics import Metrics
from collision_learner.model import ModelConfig
from collision_learner.policy import SafetyVeto as Veto
from collision_learner.schedule import iteration_of, speed_for_run
from collision_learner.training import Trainer, TrainingConfig
from uav_grid_sim.commands import StepHalves, cells_of, message_step, pose_of
from uav_grid_sim.motion import SPEEDS
from uav_grid_sim.node_main import BACKLOG, latched_qos, run_node, sensor_qos

RESET_RETRY_SECONDS = 2.0


class LearnerNode(Node):
    def __init__(self):
        super().__init__("learner")
        model_defaults, training_defaults = ModelConfig(), TrainingConfig()

        def parameter(name, default, description):
            return self.declare_parameter(name, default, ParameterDescriptor(description=description)).value

        model = ModelConfig(
            window_length=parameter("window_length", model_defaults.window_length, "readings per event (n)"),
            max_range=parameter("max_range", model_defaults.max_range, "sensor range in cells"),
            hidden_size=parameter("hidden_size", model_defaults.hidden_size, "LSTM units"),
            threshold=parameter("threshold", model_defaults.threshold, "collision probability threshold"),
            input_scale=parameter("input_scale", model_defaults.input_scale, "cells per network input unit"))
        training = TrainingConfig(
            learning_rate=parameter("learning_rate", training_defaults.learning_rate, "Adam learning rate"),
            batch_size=parameter("batch_size", training_defaults.batch_size, "mini-batch size"),
            min_epochs=parameter("min_epochs", training_defaults.min_epochs, "epochs a phase trains at least"),
            min_steps=parameter("min_steps", training_defaults.min_steps, "...or mini-batch steps, whichever first"),
            max_epochs=parameter("max_epochs", training_defaults.max_epochs, "epochs a phase trains at most"),
            fit_margin=parameter("fit_margin", training_defaults.fit_margin, "margin that counts memory as fitted"),
            balance_classes=parameter("balance_classes", training_defaults.balance_classes,
                                      "weigh collisions by the safe/collision ratio of memory"))
        seed = parameter("seed", 0, "seed of the weight initialisation and batch order")
        self.iterations = parameter("iterations", 0, (
            "after this many iterations the learner stops resetting the world, so the run ends there (0: never)"))
        self.cell_size = parameter("cell_size", 1.0, "metres per cell, as in grid_sim")
        self.checkpoint_dir = Path(parameter("checkpoint_dir", "learner_checkpoint", (
            "folder of checkpoint.pt (written after every training phase, resumed from at start) and of the "
            "model.pt and memory.npz that learner/save writes")))
        fresh = parameter("fresh", False, "start over: move an existing checkpoint.pt aside instead of resuming")

        self.classifier = CollisionClassifier(model, seed)
        self.trainer = Trainer(self.classifier.network, training, seed)
        self.memory = EventMemory()
        self.veto = Veto(self.classifier, self.memory)
        self.test_events = all_events(model.window_length, model.max_range)
        self.test_labels = true_labels(self.test_events)
        self.collisions = 0
        self.metrics = None
        self.last_report = None
        resumed = self._resume(fresh)
        self._lock = threading.Lock()          # memory, window and model against the training thread
        self.labeller = EventLabeller(model.window_length, self.memory)
        self._training = self._after_collision = False
        self._worker = None
        self._halves = StepHalves()

        self.veto_publisher = self.create_publisher(SafetyVeto, "veto", BACKLOG)
        # transient local: a viewer matched late still gets the phases it missed (the last 10 statuses)
        self.status_publisher = self.create_publisher(LearnerStatus, "learner/status", latched_qos(10))
        self.create_subscription(Odometry, "odom", self._on_odom, sensor_qos(10))
        self.create_subscription(Range, "range", self._on_range, sensor_qos(10))
        self.create_subscription(CollisionEvent, "collision", self._on_collision, 10)
        self.create_service(Trigger, "learner/retrain", self._on_retrain)
        self.create_service(Trigger, "learner/save", self._on_save)
        self.reset_client = self.create_client(Trigger, "reset")
        self._reset_wanted, self._reset_sent = False, None      # sent: monotonic time, None if not yet
        self.create_timer(0.1, self._retry_reset)
        self.create_timer(0.5, self.publish_status)
        self.publish_status()
        if resumed:      # the run it left may have ended in a collision that nobody will reset now
            self._reset_world()

    def _resume(self, fresh: bool) -> bool:
        """Before any ROS entity exists: a checkpoint that cannot be read stops the node, never half-loaded."""
        if fresh:
            aside = move_aside(self.checkpoint_dir)
            if aside is not None:
                self.get_logger().info(f"fresh start: the previous checkpoint is now {aside}")
            return False
        state = read_checkpoint(self.checkpoint_dir)
        if state is None:
            return False
        run = restore(state, self.trainer, self.memory)
        self.collisions = int(run["collisions"])
        self.veto.model_changed()
        self.metrics = self._evaluate()
        self.get_logger().info(f"resumed from {self.checkpoint_dir / FILE_NAME}: {self.collisions} collisions "
                               f"learnt, {len(self.memory)} events in memory")
        return True

    def _evaluate(self) -> Metrics:
        return Metrics.of(self.classifier.predict(self.test_events), self.test_labels)

    def _reset_world(self) -> None:
        """Asks grid_sim for a reset now if it serves, or as soon as it does, and again every
        RESET_RETRY_SECONDS until it answers: a simulator killed and restarted meanwhile never gets a
        request sent to the one before it. Any thread."""
        self._reset_wanted, self._reset_sent = True, None
        if self.reset_client.service_is_ready():
            self._send_reset()

    def _send_reset(self) -> None:
        self._reset_sent = time.monotonic()
        self.reset_client.call_async(Trigger.Request()).add_done_callback(self._on_reset_done)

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

    @property
    def speed(self) -> int:
        return speed_for_run(self.collisions)

    def _on_odom(self, odom: Odometry) -> None:
        for step in self._halves.add(message_step(odom), odometry=odom):
            self._on_step(*step)

    def _on_range(self, reading: Range) -> None:
        for step in self._halves.add(message_step(reading), reading=reading):
            self._on_step(*step)

    def _on_step(self, step: int, reading: Range, odom: Odometry) -> None:
        with self._lock:
            event = self.labeller.step(step, cells_of(reading, self.cell_size), pose_of(odom, self.cell_size),
                                       self.speed, judging=not self._training)
            decision = self.veto.decide(event) if event is not None else None
        answer = SafetyVeto(stamp=reading.header.stamp, step=step, veto=True,
                            collision_probability=float("nan"), known=False, speed=self.speed)
        if decision is not None:       # no answer yet (window filling, training) forbids forward: fail-safe
            answer.veto, answer.known = decision.veto, decision.known
            answer.collision_probability = decision.probability
        self.veto_publisher.publish(answer)

    def _on_collision(self, collision: CollisionEvent) -> None:
        with self._lock:
            learnt = not self._training and self.labeller.collision(collision.step) is not None
        if not learnt:       # its event is unknown (a lost reading, the window filling): the run goes on
            self.get_logger().warning(f"collision at step {collision.step} does not follow a known event; "
                                      f"not learnt, resetting the world")
            self._reset_world()
            return
        self.get_logger().info(f"collision {self.collisions + 1} at speed {collision.speed}: training")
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
        with self._lock:
            events, labels = self.memory.arrays()
        report = self.trainer.train(events, labels)
        metrics = self._evaluate()
        with self._lock:
            self.last_report, self.metrics = report, metrics
            self.veto.model_changed()
            if self._after_collision:
                self.collisions += 1
            write_checkpoint(self.checkpoint_dir, self.trainer, self.memory, {"collisions": self.collisions})
            self._training = False
        self.publish_status()
        if self._after_collision and not (self.iterations and self.collisions >= self.iterations * len(SPEEDS)):
            self._reset_world()

    def _on_retrain(self, request, response):
        if self._training or not len(self.memory):
            response.success = False
            response.message = "already training" if self._training else "memory is empty: nothing to train on"
            return response
        self._start_training(after_collision=False)
        response.success = True
        response.message = f"training on {len(self.memory)} events; learner/status reports the result"
        return response

    def destroy_node(self) -> None:
        if self._worker is not None:
            self._worker.join()          # a phase in flight finishes; its thread must not outlive rclpy
        super().destroy_node()

    def _on_save(self, request, response):
        with self._lock:
            self.checkpoint_dir.mkdir(parents=True, exist_ok=True)
            self.classifier.save(self.checkpoint_dir / "model.pt")
            save_memory(self.memory, self.checkpoint_dir / "memory.npz")
        response.success, response.message = True, f"saved model.pt and memory.npz in {self.checkpoint_dir}"
        return response

    def publish_status(self) -> None:
        with self._lock:
            status = LearnerStatus(
                phase=LearnerStatus.PHASE_TRAINING if self._training else LearnerStatus.PHASE_GATHERING,
                iteration=iteration_of(self.collisions) if self.collisions else 0, collisions=self.collisions,
                speed=self.speed, safe_events=self.memory.safe_count, collision_events=self.memory.collision_count,
                last_loss=self.last_report.loss if self.last_report else float("nan"),
                last_training_seconds=self.last_report.seconds if self.last_report else float("nan"))
            if self.metrics:
                status.precision, status.recall = self.metrics.precision, self.metrics.recall
                status.accuracy, status.misclassified = self.metrics.accuracy, self.metrics.misclassified
        status.stamp = self.get_clock().now().to_msg()
        self.status_publisher.publish(status)


def main(args=None) -> int:
    torch.set_num_threads(1)   # idle OpenMP workers spin; they would steal the cores the other nodes need
    return run_node("learner", LearnerNode, args)


if __name__ == "__main__":
    sys.exit(main())
