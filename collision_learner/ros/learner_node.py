"""``learner``: the learner core behind ROS topics.

Subscribes ``range`` and ``odom`` (what the world did at each step), each further sensor's ``range_left_45``, ...
(``sensors``, as grid_sim's; a step is taken once all its readings are in, matched by step, and refused with a
warning when one of them is lost) and ``collision``. For every step it publishes ``veto``
(uav_collision_msgs/SafetyVeto, with the forward reading's header and the step); a forward move that
arrived safely (odom shows the UAV advanced ``speed`` cells) labels the previous event safe, a collision
labels it a collision and starts a training phase in a worker thread, after which the learner calls the
simulator's ``reset``. ``~/status`` reports phase, counts and test-set metrics. Services ``~/retrain`` and
``~/save`` (std_srvs/Trigger). The speed schedule 1 -> 2 -> 3 follows the collisions learnt, as in the
in-process loop.

With ``uavs`` > 1 it serves a fleet, each UAV's topics and ``reset`` under ``uav<i>/``: one memory, one model,
and the fleet's steps answered in rounds (``collision_learner.core.rounds``), so a fleet in lockstep learns what
``SelfLearner`` learns with the same worlds and seeds.
"""

import dataclasses
import functools
import sys
import threading
import time
from pathlib import Path

import torch
from uav_collision_msgs.msg import LearnerStatus, SafetyVeto
from uav_collision_msgs.srv import Reset

from collision_learner.core.checkpoint import FILE_NAME, check_folder, move_aside
from collision_learner.core.learner import LearnerCore
from collision_learner.core.model import RISK, ModelConfig
from collision_learner.core.policy import TEST_BUDGET, VETO_SCOPE
from collision_learner.core.rounds import Rounds
from collision_learner.core.run_settings import CHECKPOINT_DIR, FRESH, ITERATIONS, SEED, UAV_TIMEOUT
from collision_learner.core.training import TrainingConfig
from collision_learner.ros.publisher_watch import publishers_of
from collision_learner.ros.step_pairing import StepParts
from uav_collision_common.diagnostics import ERROR, OK, WARN, report_diagnostics
from uav_collision_common.endpoints import client, publisher, service, steady_timer, subscription
from uav_collision_common.interface import UAVS, uav_prefix
from uav_collision_common.managed import ManagedNode
from uav_collision_common.node_runner import request_stop, run_node
from uav_collision_common.parameters import declare, declare_config, on_change
from uav_grid_sim.motion import HEADING_COUNT, SPEEDS, Pose
from uav_grid_sim.wire import CELL_SIZE, cells_of, message_step, pose_of

RESET_RETRY_SECONDS = 2.0
LOST_STEPS = 10       # a collision this many steps after the last reading may be real: readings were lost
MISSING_SENSOR_SECONDS = 5.0     # a sensor topic nobody publishes while the odometry is: said after this long


class UavLink:
    """One UAV as the learner sees it: its ``range``, ``odom`` and ``collision`` in, its ``veto`` out, its
    ``reset`` called, all under its prefix (``interface.uav_prefix``)."""

    def __init__(self, node: "LearnerNode", index: int, prefix: str):
        self.node, self.index = node, index
        self.of = f" of {prefix.rstrip('/')}" if prefix else ""     # for log lines
        sensors = node.model_config.sensor_list
        self._parts = StepParts(len(sensors))
        self.veto_publisher = publisher(node, "veto", prefix)
        subscription(node, "odom", node.when_active(self._on_odom), best_effort=True, uav=prefix)
        for index, sensor in enumerate(sensors):
            subscription(node, "range", node.when_active(functools.partial(self._on_range, index)), best_effort=True,
                         uav=prefix, suffix=sensor.suffix)
        self.range_topic = prefix + "range"
        self.sensor_topics = [self.range_topic + sensor.suffix for sensor in sensors]
        self.odom_topic = prefix + "odom"
        self._unpublished_since = {}      # sensor topic: since when no node publishes it, while odom is published
        self.missing = []                 # the sensor topics waited for longer than MISSING_SENSOR_SECONDS
        subscription(node, "collision", node.when_active(lambda collision: node.deliver(self, collision)), uav=prefix)
        self.reset_client = client(node, "reset", prefix)
        self._reset_wanted, self._reset_sent = False, None      # sent: monotonic time, None if not yet
        self.last_answer = None           # the SafetyVeto last published, for a repeat of its step

    def check_senders(self) -> None:
        """Readings from two simulators in the same topics would be glued into nonsense events, and a sensor that
        no simulator has (grid_sim's sensors not the learner's) leaves every step incomplete: say so."""
        self._check_sensors_published(time.monotonic())
        topic = self.node.resolve_topic_name(self.range_topic)
        senders = sorted(publishers_of(self.node, self.range_topic))
        if len(senders) > 1:
            self.node.get_logger().error(f"{len(senders)} nodes publish {topic}: {', '.join(senders)}; one simulator "
                                         f"a UAV, or its readings and steps mix", throttle_duration_sec=10.0)

    def _check_sensors_published(self, now: float) -> None:
        simulated = self.node.count_publishers(self.odom_topic) > 0
        for topic in self.sensor_topics:
            if simulated and not self.node.count_publishers(topic):
                self._unpublished_since.setdefault(topic, now)
            else:
                self._unpublished_since.pop(topic, None)
        self.missing = [self.node.resolve_topic_name(topic) for topic, since in self._unpublished_since.items()
                        if now - since >= MISSING_SENSOR_SECONDS]
        if self.missing:
            self.node.get_logger().warning(
                f"waiting for {', '.join(self.missing)}: no node publishes it, though "
                f"{self.node.resolve_topic_name(self.odom_topic)} is published; no step is complete without it, so "
                f"no veto comes (the simulator's sensors must be the learner's: "
                f"sensors {self.node.model_config.sensors})", throttle_duration_sec=10.0)

    def _on_odom(self, odom) -> None:
        step = message_step(odom)
        if self.last_answer is not None and step == self.last_answer.step:
            self.veto_publisher.publish(self.last_answer)    # a repeat (grid_sim's repeat_after): ours may be lost
        self._take(self._parts.add(step, odometry=odom))

    def answer(self, veto) -> None:
        self.last_answer = veto
        self.veto_publisher.publish(veto)

    def _on_range(self, sensor: int, reading) -> None:
        self._take(self._parts.add(message_step(reading), reading=reading, sensor=sensor))

    def _take(self, steps: list) -> None:
        """Step 0 is a simulator's state before any run (a run starts with a reset): no controller acts on it,
        and whether it arrives depends on when the learner matched, so it would shift the fleet's rounds."""
        if self._parts.incomplete:
            self.node.get_logger().warning(
                f"step {', '.join(map(str, self._parts.incomplete))}{self.of} refused: not all of its "
                f"{self._parts.sensors} readings arrived (a sensor's message lost); its run's window starts over",
                throttle_duration_sec=5.0)
            self._parts.incomplete.clear()
        for step in steps:
            if step[0] > 0:
                self.node.deliver(self, step)

    def reset_world(self) -> None:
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

    def retry_reset(self) -> None:
        if not self._reset_wanted or not self.reset_client.service_is_ready():
            return
        if self._reset_sent is None:
            self._send_reset()
        elif time.monotonic() - self._reset_sent > RESET_RETRY_SECONDS:
            self.node.get_logger().warning(f"no answer to reset{self.of} in {RESET_RETRY_SECONDS} s: asking again")
            self._send_reset()


class LearnerNode(ManagedNode):
    def __init__(self, cli_args=None):
        """``cli_args``: this node's own ROS arguments, when it shares its process (``composition``). Parameters
        only: the core, the checkpoint it resumes and every endpoint come with ``configure``."""
        super().__init__("learner", cli_args=cli_args)
        self.model_config = declare_config(self, ModelConfig)
        self.training_config = declare_config(self, TrainingConfig)
        self.seed, self.veto_scope = declare(self, SEED), declare(self, VETO_SCOPE)
        self.test_budget = declare(self, TEST_BUDGET)
        self.iterations = declare(self, ITERATIONS)
        self.cell_size = declare(self, CELL_SIZE)
        self.checkpoint_dir = Path(declare(self, CHECKPOINT_DIR))
        self.fresh, self.uavs, self.uav_timeout = declare(self, FRESH), declare(self, UAVS), declare(self, UAV_TIMEOUT)
        self.core = self._worker = None
        self._lock = threading.Lock()          # memory, windows, rounds and model against the training thread
        on_change(self, {RISK: self._set_risk, ITERATIONS: self._set_iterations})

    def configure(self) -> None:
        """The core, resumed from the checkpoint (a CheckpointError, a ValueError, fails the transition), and
        the endpoints. ``fresh`` moves the checkpoint aside at the first configure only: after a cleanup the
        node resumes what it learnt."""
        self.core = LearnerCore(self.model_config, self.training_config, self.seed, self.veto_scope, self.uavs,
                                self.test_budget)
        self._resumed = self._resume(self.fresh)
        self.get_logger().info(self.core.describe())
        self.fresh = False
        self._training = False                 # any phase: steps are not judged
        self._holding = False                  # a phase after collisions: the round's steps wait for its model
        self.rounds = Rounds(self.uavs, self.uav_timeout)
        self.links = [UavLink(self, index, uav_prefix(index, self.uavs)) for index in range(self.uavs)]

        self.status_publisher = publisher(self, "learner/status")
        service(self, "learner/retrain", self._on_retrain)
        service(self, "learner/save", self._on_save)
        steady_timer(self, 0.1, self.when_active(self._on_tick))
        steady_timer(self, 0.5, self.when_active(self.publish_status))
        report_diagnostics(self, self._diagnostics)
        steady_timer(self, 1.0, self.when_active(lambda: [link.check_senders() for link in self.links]))

    def on_activate(self, state):
        """The first status at once; a resumed learner's runs may have ended in collisions nobody will reset."""
        result = super().on_activate(state)
        self.publish_status()
        if self._resumed:
            self._resumed = False
            for link in self.links:
                self._reset(link)
        return result

    def _set_risk(self, risk: float) -> None:
        with self._lock:
            self.model_config = dataclasses.replace(self.model_config, risk=risk)
            if self.core is not None:
                self.core.set_risk(risk)

    def _set_iterations(self, iterations: int) -> None:
        self.iterations = iterations

    def _diagnostics(self) -> tuple:
        core = self.core
        with self._lock:
            report, metrics = core.last_report, core.metrics
            values = {"phase": "training" if self._training else "gathering", "iteration": core.iteration,
                      "collisions learnt": core.collisions, "safe events": core.memory.safe_count,
                      "collision events": core.memory.collision_count,
                      "last loss": f"{report.loss:.4f}" if report else "none yet",
                      "accuracy": f"{100 * metrics.accuracy:.2f}%" if metrics else "none yet",
                      "misclassified": metrics.misclassified if metrics else "none yet"}
        if getattr(self, "exit_code", 0):
            return ERROR, "stopping: the checkpoint cannot be written", values
        missing = [topic for link in self.links for topic in link.missing]
        if missing:
            return WARN, f"waiting for {', '.join(missing)}: no node publishes it", values
        return OK, "finished its iterations" if self._finished() else values["phase"], values

    def _resume(self, fresh: bool) -> bool:
        """Before any ROS entity exists: a checkpoint that cannot be read stops the node, never half-loaded."""
        if fresh:
            check_folder(self.checkpoint_dir)
            aside = move_aside(self.checkpoint_dir)
            if aside is not None:
                self.get_logger().info(f"fresh start: the previous checkpoint is now {aside}")
            return False
        if not self.core.resume(self.checkpoint_dir):
            return False
        self.get_logger().info(f"resumed from {self.checkpoint_dir / FILE_NAME}: {self.core.collisions} collisions "
                               f"learnt, {len(self.core.memory)} events in memory")
        return True

    def _reset(self, link: "UavLink") -> None:
        link.reset_world()
        self.rounds.answered(link.index, time.monotonic())

    def _on_tick(self) -> None:
        for link in self.links:
            link.retry_reset()
        self._take_round()           # a round may be complete because a silent UAV's time ran out

    def deliver(self, link: "UavLink", delivery) -> None:
        """A step ``(step, readings, odom)`` or a CollisionEvent from one UAV: held until its round is complete."""
        with self._lock:
            self.rounds.deliver(link.index, delivery, time.monotonic())
        self._take_round()

    def _take_round(self) -> None:
        """The round in UAV order: its collisions first, then, after the phase they start (if any), its steps."""
        with self._lock:
            if self._holding or self._finished():     # finished: the fleet stops where its last round left it
                return
            left_out = self.rounds.left_out
            deliveries = self.rounds.take(time.monotonic())
            if deliveries and self.rounds.left_out != left_out:
                self._say_who_is_left_out(left_out)
            steps, learnt = [], []
            for uav, delivery in deliveries:
                if isinstance(delivery, tuple):
                    steps.append((uav, delivery))
                elif self._collision(self.links[uav], delivery, self.core.collisions + len(learnt) + 1):
                    learnt.append(uav)
            if not learnt:
                self._answer(steps)
                return
            self._holding = True
        self._start_training(held=steps, collided=learnt)

    def _say_who_is_left_out(self, before: set) -> None:
        for uav in sorted(self.rounds.left_out - before):
            self.get_logger().warning(f"nothing{self.links[uav].of} for {self.rounds.timeout} s: the fleet goes on "
                                      f"without it until it sends again")
        for uav in sorted(before - self.rounds.left_out):
            self.get_logger().info(f"the fleet's rounds wait{self.links[uav].of} again")

    def _collision(self, link: "UavLink", collision, number: int) -> bool:
        """Learnt, as the fleet's collision ``number``, if it fits what the learner saw (the step after the last
        reading, the pose the UAV stayed at), at the speed it happened (a controller behind safety_filter picks its
        own). One that cannot be learnt but may be real (a few steps after the last reading: lost readings)
        still resets the world so the run goes on; any other is ignored: a second publisher."""
        where = Pose(collision.x, collision.y, collision.heading)
        last_step = self.core.labellers[link.index].last_step
        if not self._training and self.core.collided(collision.step, where, collision.speed, link.index) is not None:
            self.get_logger().info(f"collision {number}{link.of} at speed {collision.speed}: training")
            return True
        if self._training or last_step is None or not last_step < collision.step <= last_step + LOST_STEPS:
            self.get_logger().warning(f"ignored a collision{link.of} at step {collision.step} that does not fit what "
                                      f"the learner saw (last step {last_step})", throttle_duration_sec=5.0)
            return False
        self.get_logger().warning(f"collision{link.of} at step {collision.step} does not follow a known event; "
                                  f"not learnt, resetting the world", throttle_duration_sec=5.0)
        self._reset(link)
        return False

    def _answer(self, steps: list) -> None:
        """The veto of each step, in UAV order; under the lock."""
        sensors = self.model_config.sensor_list
        for uav, (step, readings, odom) in steps:
            link = self.links[uav]
            speed = self.core.speed(uav)
            pose = pose_of(odom, self.cell_size)
            cells = tuple(cells_of(reading, (pose.heading + sensor.turns) % HEADING_COUNT, self.cell_size)
                          for reading, sensor in zip(readings, sensors))
            try:
                decision = self.core.observe(step, cells, pose, judging=not self._training, uav=uav)
            except ValueError as error:          # the step is not stored; the next one starts a new window
                self.get_logger().error(f"step {step}{link.of} refused: {error}", throttle_duration_sec=5.0)
                decision = None
            answer = SafetyVeto(header=readings[self.model_config.forward].header, step=step, veto=True, judged=False,
                                collision_probability=float("nan"), known=False, speed=speed)
            if decision is not None:       # no answer yet (window filling, training) forbids forward: fail-safe
                answer.veto, answer.known, answer.judged = decision.veto, decision.known, decision.judged
                answer.collision_probability = decision.probability
                every_speed = self.core.decide_every_speed(uav)
                answer.veto_at_speed = [choice.veto for choice in every_speed]
                answer.probability_at_speed = [choice.probability for choice in every_speed]
                answer.judged_at_speed = [choice.judged for choice in every_speed]
            link.answer(answer)
            self.rounds.answered(uav, time.monotonic())

    def _start_training(self, held: list = (), collided: list = ()) -> None:
        """Train in a worker thread; the executor thread keeps publishing status (and, for a retraining,
        answering readings)."""
        self._training = True
        self.publish_status()
        self._worker = threading.Thread(target=self._train, args=(list(held), list(collided)), daemon=True)
        self._worker.start()

    def _train(self, held: list, collided: list) -> None:
        """The worker thread. It ends the phase itself: the events executor has no guard conditions to hand
        the end back to the executor thread, and publishing and calling a service are thread-safe. The
        checkpoint is written once the round's steps are judged, so it holds what ``SelfLearner`` holds after
        the same round."""
        self.core.learn(self._lock)
        with self._lock:
            self._training = False
            if not self._finished():
                for uav in collided:
                    self._reset(self.links[uav])
            self._answer(held)
            try:
                self.core.save_checkpoint(self.checkpoint_dir)
            except OSError as error:     # what it learnt would be lost on a crash: stop, and say why
                self.get_logger().fatal(f"cannot write the checkpoint in {self.checkpoint_dir}: "
                                        f"{error.strerror or error}; stopping (the previous checkpoint is intact)")
                self.exit_code = 1
                request_stop()
                return
            self._holding = False
        self.publish_status()
        self._take_round()

    def _finished(self) -> bool:
        return bool(self.iterations) and self.core.collisions >= self.iterations * len(SPEEDS)

    def _on_retrain(self, request, response):
        if not self.active or self._training or not len(self.core.memory):
            response.success = False
            response.message = "inactive: activate the learner first" if not self.active else \
                "already training" if self._training else "memory is empty: nothing to train on"
            return response
        self._start_training()
        response.success = True
        response.message = f"training on {len(self.core.memory)} events; learner/status reports the result"
        return response

    def release(self) -> None:
        """A phase in flight finishes (its thread must not outlive the endpoints); then, however the node stops or
        is cleaned up (Ctrl-C, SIGTERM, a finished stack, ros2 lifecycle), model.pt and memory.npz are written
        beside the checkpoint, unless the checkpoint could not be written either."""
        if self._worker is not None:
            self._worker.join()
            self._worker = None
        if len(self.core.memory) and not getattr(self, "exit_code", 0):
            self._export()

    def _on_save(self, request, response):
        response.success, response.message = self._export()
        return response

    def _export(self) -> tuple:
        """(saved, what happened): model.pt and memory.npz written, or the reason they could not be."""
        try:
            with self._lock:
                self.core.export(self.checkpoint_dir)
        except OSError as error:
            message = f"cannot save model.pt and memory.npz in {self.checkpoint_dir}: {error.strerror or error}"
            self.get_logger().error(message)
            return False, message
        return True, f"saved model.pt and memory.npz in {self.checkpoint_dir}"

    def publish_status(self) -> None:
        core = self.core
        with self._lock:
            report, metrics = core.last_report, core.metrics
            status = LearnerStatus(
                phase=LearnerStatus.PHASE_TRAINING if self._training else LearnerStatus.PHASE_GATHERING,
                iteration=core.iteration, collisions=core.collisions, speed=core.speed(), finished=self._finished(),
                safe_events=core.memory.safe_count, collision_events=core.memory.collision_count,
                contradicted_events=core.memory.contradicted_count,
                vetoes_tested=core.tests_made, tests_collided=core.tests_collided,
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
