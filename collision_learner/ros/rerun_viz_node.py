"""``rerun_viz``: watch any run of the stack in Rerun, from its topics alone.

Subscribes ``map``, ``range`` (and each further sensor's, ``sensors`` as grid_sim's), ``odom``, ``movers``,
``veto``, ``collision`` and ``learner/status`` and logs them
through ``collision_learner.view.rerun_view`` (the same entities as ``experiment --rerun-*``). A step is
logged once its reading, odometry and veto are in (without a veto when the next step comes first); a
step that does not follow the previous one (``labelling.follows``, the learner's rule) starts a new run. Sink
parameters (``rerun_sink.RerunSink``): ``spawn``, ``connect``
or ``serve`` if set, else ``save`` (an .rrd file, written as the run goes and closed on exit; it rolls over at
``save_limit_mb``). With ``uavs`` > 1
it shows a fleet: each UAV's topics under ``uav<i>/``, on the same map view.
"""

import functools
import math
import os
import sys

import numpy as np
from uav_collision_msgs.msg import LearnerStatus

from collision_learner.core.labelling import follows
from collision_learner.ros.step_pairing import StepParts
from collision_learner.view.rerun_sink import SAVE_LIMIT, SINK_SETTINGS, RerunSink
from collision_learner.view.rerun_view import RunView, default_blueprint
from uav_collision_common.diagnostics import OK, report_diagnostics
from uav_collision_common.endpoints import steady_timer, subscription
from uav_collision_common.interface import UAVS, uav_prefix
from uav_collision_common.node_runner import run_node
from uav_collision_common.parameters import declare
from uav_collision_common.sink import SinkNode
from uav_grid_sim.motion import HEADING_COUNT, Pose
from uav_grid_sim.sensor import MAX_RANGE, SENSORS, parse_sensors
from uav_grid_sim.wire import CELL_SIZE, cells_of, message_step, pose_of

ROLL_CHECK_SECONDS = 1.0


class UavTrack:
    """One UAV's topics into its own ``RunView`` (a fleet's UAV ``i`` under ``uav<i>/``)."""

    def __init__(self, node: "RerunVizNode", recording, index: int, prefix: str):
        sensors = node.sensors
        self.node, self.view = node, RunView(recording, prefix, index, sensors)
        self._parts = StepParts(len(sensors))
        # step: the movers' cells, published just before its readings on a topic of their own, so they may come
        # after them (or, for a view that matched late, only with a repeat of the step): read when it is logged
        self._movers = {}
        self._early_veto = None                   # (step, probability) of a veto that beat its step
        self._waiting = None                      # (step, pose, readings) waiting for its veto
        self.last_step = self._last_pose = None
        self._new_run = True                      # the next step starts a run: at start-up, after a collision
        self.steps_seen = 0
        subscription(node, "map", self._on_map, catch_up=True, uav=prefix)
        for sensor_index, sensor in enumerate(sensors):
            subscription(node, "range", functools.partial(self._on_range, sensor_index), uav=prefix,
                         suffix=sensor.suffix)
        subscription(node, "odom", self._on_odom, uav=prefix)
        subscription(node, "movers", self._on_movers, uav=prefix)
        subscription(node, "veto", self._on_veto, uav=prefix)
        subscription(node, "collision", self._on_collision, uav=prefix)

    def _on_map(self, grid) -> None:
        cells = np.array(grid.data, dtype=np.int16).reshape(grid.info.height, grid.info.width)
        self.view.map(cells >= 50)

    def _on_range(self, sensor: int, reading) -> None:
        self._take_steps(self._parts.add(message_step(reading), reading=reading, sensor=sensor))

    def _on_odom(self, odom) -> None:
        self._take_steps(self._parts.add(message_step(odom), odometry=odom))

    def _on_movers(self, markers) -> None:
        if markers.markers:
            cell = self.node.cell_size
            self._movers[message_step(markers.markers[0])] = [
                (int(marker.pose.position.x // cell), int(marker.pose.position.y // cell))
                for marker in markers.markers]

    def _take_steps(self, steps: list) -> None:
        self._parts.incomplete.clear()            # a step lost in part is left out of the view, as a lost one
        for step, readings, odom in steps:
            self._log_waiting(math.nan)
            pose = pose_of(odom, self.node.cell_size)
            if self._new_run or not follows(self.last_step, self._last_pose, step, pose):
                self.view.reset(step)
                self._new_run = False
            self.last_step, self._last_pose = step, pose
            self.steps_seen += 1
            cells = tuple(cells_of(reading, (pose.heading + sensor.turns) % HEADING_COUNT, self.node.cell_size)
                          for reading, sensor in zip(readings, self.node.sensors))
            self._waiting = (step, pose, cells)
            if self._early_veto is not None and self._early_veto[0] == step:
                self._log_waiting(self._early_veto[1])

    def _log_waiting(self, probability: float) -> None:
        if self._waiting is not None:
            step, pose, readings = self._waiting
            movers = self._movers.pop(step, [])
            for stale in [earlier for earlier in self._movers if earlier < step]:
                del self._movers[stale]
            self.view.step(step, pose, readings, probability, movers)
            self._waiting = None

    def _on_veto(self, veto) -> None:
        if self._waiting is not None and self._waiting[0] == veto.step:
            self._log_waiting(veto.collision_probability)
        else:
            self._early_veto = (veto.step, veto.collision_probability)

    def _on_collision(self, collision) -> None:
        self._log_waiting(math.nan)
        self.view.collision(collision.step, Pose(collision.x, collision.y, collision.heading), collision.speed)
        self.last_step, self._new_run = collision.step, True

    def close(self) -> None:
        self._log_waiting(math.nan)
        self.view.close()


class RerunVizNode(SinkNode):
    def __init__(self):
        super().__init__("rerun_viz")
        sink = RerunSink.from_parameters(**{setting.name: declare(self, setting) for setting in SINK_SETTINGS})
        self.sink, self.save_limit = sink, declare(self, SAVE_LIMIT)
        self.cell_size = declare(self, CELL_SIZE)
        self.sensors = parse_sensors(declare(self, SENSORS), declare(self, MAX_RANGE))
        uavs = declare(self, UAVS)
        self.recording = recording = sink.open()
        self.get_logger().info(f"logging the run to Rerun: {sink}")
        self.tracks = [UavTrack(self, recording, index, uav_prefix(index, uavs)) for index in range(uavs)]
        self._started = self._learnt = 0          # collision counts of the phases logged as started / done
        self._undecided = False                   # an event met with both outcomes: the panels are the world's
        # transient local, like the learner's publisher, to get the statuses published before it matched
        subscription(self, "learner/status", self._on_status, catch_up=True)
        report_diagnostics(self, lambda: (OK, f"logging to {sink}", {
            "steps seen": sum(track.steps_seen for track in self.tracks), "phases logged": self._learnt}))
        self._fresh_size = 0          # of the file at its start, after a roll-over: the limit is on what follows
        if sink.save is not None and self.save_limit > 0:
            steady_timer(self, ROLL_CHECK_SECONDS, self._roll_over_if_too_big)

    def _roll_over_if_too_big(self) -> None:
        try:
            size = os.path.getsize(self.sink.save)
        except OSError:
            return                            # not written yet
        if size < self.save_limit * 1e6 + self._fresh_size:
            return
        for track in self.tracks:
            track.view.flush()
        earlier = self.sink.roll_over(self.recording, default_blueprint(outcome_decided=not self._undecided))
        for track in self.tracks:
            track.view.restate()
        self.recording.flush()
        self._fresh_size = os.path.getsize(self.sink.save)     # the layout and the map (the layout is ~0.1 MB)
        self.get_logger().info(f"{self.sink.save} reached save_limit_mb ({self.save_limit:g} MB): its run so far is "
                               f"in {earlier}, and it goes on from the map and the collisions so far")

    def _on_status(self, status) -> None:
        """The fleet's learning, logged once, at UAV 0's latest step."""
        view, step = self.tracks[0].view, self.tracks[0].last_step or 0
        # The learner publishes from two threads, so a periodic status may arrive after a newer one: each
        # phase is logged once, by the collision count it is for, not by phase changes.
        if status.phase == LearnerStatus.PHASE_TRAINING and status.collisions + 1 > self._started:
            self._started = status.collisions + 1
            view.training(step, started=True)
        elif status.phase == LearnerStatus.PHASE_GATHERING and status.collisions > self._learnt:
            view.training(step, started=False, summary=f"loss {status.last_loss:.4f}")
            metrics = {"precision": status.precision, "recall": status.recall, "accuracy": status.accuracy,
                       "misclassified": status.misclassified}
            if status.contradicted_events and not self._undecided:      # the learner met an event both ways
                self._undecided = True
                view.outcome_undecided()
            view.learnt(status.iteration, step, metrics, status.last_loss, status.last_training_seconds,
                        status.safe_events, status.collision_events, sum(track.steps_seen for track in self.tracks),
                        status.contradicted_events, status.vetoes_tested, status.tests_collided)
            self._learnt = status.collisions

    def destroy_node(self) -> None:
        for track in self.tracks:
            track.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node("rerun_viz", RerunVizNode, args)


if __name__ == "__main__":
    sys.exit(main())
