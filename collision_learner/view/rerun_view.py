"""The live view of a run in Rerun, for the in-process loop and the ``rerun_viz`` node alike (no ROS here).

Entities (timelines ``step`` and ``iteration``):
  world/obstacles (static image, a pixel a cell), world/start, world/uav (point), world/heading (arrow),
  world/ray (each sensor's, to what it reads), world/movers (the moving obstacles),
  world/trail (the last ``TRAIL_STEPS`` steps of the current run), readings/forward, readings/left_45, ... (each
  sensor's reading in cells, per step),
  world/collisions (every collision so far, coloured by speed); veto/probability per step;
  metrics/{precision,recall,accuracy}, errors/misclassified (on the test set, shown where an event decides its
  outcome), tests/{made,collided} (the vetoes let through as tests, shown where it does not),
  training/{loss,seconds}, memory/{safe,collision,both_outcomes}, movements/cumulative (Fig. 3) per collision learnt;
  log (collisions, training start and end, resets).
A fleet's UAV ``uav1/`` has its own world/uav1/... (map, UAV, trail, collisions) and veto/uav1/probability; the
learning curves are the fleet's, and show the whole run, not a window around the latest step.
Per-step entities are buffered and sent as columns (``send_columns``) at every collision, reset, close
and every ``FLUSH_STEPS`` steps, because one ``log`` call a step is far slower (docs/design-notes.md).
"""

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from uav_grid_sim.motion import HEADING_COUNT, HEADING_VECTORS, Pose
from uav_grid_sim.sensor import MAX_RANGE, Sensor

APPLICATION_ID = "uav_collision_learning"
FLUSH_STEPS = 100
# a run of a learner that no longer collides never ends: its whole trail, logged at every flush, would grow
# the recording quadratically
TRAIL_STEPS = 500
UAV_COLOURS = ((120, 120, 255), (230, 90, 200), (0, 170, 170), (150, 100, 40), (100, 100, 100), (90, 180, 255),
               (200, 60, 60), (60, 140, 60))        # a fleet's UAVs and trails, in turn
MOVER_COLOUR = (150, 60, 200)
SPEED_COLOURS = {1: (40, 160, 60), 2: (240, 160, 0), 3: (220, 30, 30)}
SERIES = ("metrics/precision", "metrics/recall", "metrics/accuracy", "errors/misclassified", "training/loss",
          "training/seconds", "memory/safe", "memory/collision", "movements/cumulative", "memory/both_outcomes",
          "tests/made", "tests/collided")


def whole_run(origin: str, name: str) -> rrb.TimeSeriesView:
    """A curve over the whole run: Rerun's default follows a window around the latest step, in which a
    finished run's curve looks flat."""
    everything = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
    return rrb.TimeSeriesView(origin=origin, name=name, axis_x=rrb.TimeAxis(view_range=everything))


def default_blueprint(outcome_decided: bool = True) -> rrb.Blueprint:
    """The map on the left; learning curves, veto and the event log on the right. Where an event does not decide its
    outcome (``outcome_decided`` false) the test set's labels mean nothing, and the vetoes tested take its place."""
    judged = (rrb.Horizontal(whole_run("metrics", "PPV, TPR, ACC on the test set"),
                             whole_run("errors", "misclassified test events")) if outcome_decided else
              whole_run("tests", "vetoes tested, and those that collided: an event does not decide its outcome here"))
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial2DView(origin="world", name="map"),
        rrb.Vertical(
            judged,
            rrb.Horizontal(whole_run("training", "training"), whole_run("memory", "memory")),
            rrb.Horizontal(whole_run("movements", "movements (Fig. 3)"),
                           rrb.TimeSeriesView(origin="veto", name="veto probability"),
                           rrb.TimeSeriesView(origin="readings", name="readings (cells)")),
            rrb.TextLogView(origin="log", name="events"))),
        rrb.TimePanel(timeline="step", play_state="following"),   # show the latest step, live or from a file
        collapse_panels=True)


def centre(x: int, y: int) -> tuple:
    """Rerun's 2D views point y down; the world's y points north, so it is logged negated (north up)."""
    return x + 0.5, -(y + 0.5)


@dataclass
class _StepBuffer:
    steps: list = field(default_factory=list)
    positions: list = field(default_factory=list)
    headings: list = field(default_factory=list)
    rays: list = field(default_factory=list)          # every sensor's, step after step
    ray_origins: list = field(default_factory=list)
    readings: list = field(default_factory=list)      # a tuple a step, in the sensors' order
    movers: list = field(default_factory=list)        # every mover's cell centre, step after step
    mover_counts: list = field(default_factory=list)
    probabilities: list = field(default_factory=list)


class RunView:
    """What happened in a run, logged as it happens, for one UAV (``uav``: a fleet's prefix such as ``uav1/``).
    Call ``close()`` to send the rest."""

    def __init__(self, recording: rr.RecordingStream, uav: str = "", index: int = 0,
                 sensors: tuple = (Sensor(0, MAX_RANGE.default),)):
        """``sensors``: ``sensor.Sensor``s, in the order of the readings ``step`` is given."""
        self.recording = recording
        self.sensor_turns = tuple(sensor.turns for sensor in sensors)
        self.reading_entities = [f"readings/{uav}{sensor.suffix.lstrip('_') or 'forward'}" for sensor in sensors]
        self.colour = UAV_COLOURS[index % len(UAV_COLOURS)]
        self.world, self.veto = f"world/{uav}", f"veto/{uav}"
        self.of = f" of {uav.rstrip('/')}" if uav else ""
        self._buffer = _StepBuffer()
        self._trail = deque(maxlen=TRAIL_STEPS)
        self._collisions = []     # (x, y, speed)
        self._last_step = 0
        self._map = None          # (blocked, start), logged again in a new file

    def map(self, blocked: np.ndarray, start: Pose = None) -> None:
        """The static map: ``blocked`` indexed [y, x] as in ``GridMap``; the start cell if known."""
        self._map = (blocked, start)
        height = blocked.shape[0]
        # one pixel a cell, northern row first, moved up so that cell (x, y) covers the centre(x, y) logged
        self.recording.log(self.world + "obstacles", rr.Image(np.where(blocked[::-1], 60, 235).astype(np.uint8),
                                                       color_model="L"), rr.Transform3D(translation=(0, -height, 0)),
                           static=True)
        if start is not None:
            self.recording.log(self.world + "start", rr.Points2D([centre(start.x, start.y)], radii=0.3,
                                                          colors=(80, 80, 255)), static=True)

    def step(self, step: int, pose: Pose, readings: tuple, veto_probability: float = math.nan,
             movers: list = ()) -> None:
        """The UAV after step ``step``: pose, every sensor's reading, the veto's probability (NaN: not judged) and
        the movers' cells."""
        dx, dy = HEADING_VECTORS[pose.heading]
        buffer = self._buffer
        buffer.steps.append(step)
        position = centre(pose.x, pose.y)
        buffer.positions.append(position)
        buffer.headings.append((dx * 0.8, -dy * 0.8))
        for turns, reading in zip(self.sensor_turns, readings):
            ray_x, ray_y = HEADING_VECTORS[(pose.heading + turns) % HEADING_COUNT]
            buffer.rays.append((ray_x * reading, -ray_y * reading))
            buffer.ray_origins.append(position)
        buffer.readings.append(readings)
        buffer.movers.extend(centre(x, y) for x, y in movers)
        buffer.mover_counts.append(len(movers))
        buffer.probabilities.append(veto_probability)
        self._trail.append(centre(pose.x, pose.y))
        self._last_step = step
        if len(buffer.steps) >= FLUSH_STEPS:
            self.flush()

    def collision(self, step: int, pose: Pose, speed: int, event: tuple = None) -> None:
        self.flush()
        self._collisions.append((pose.x, pose.y, speed))
        self.recording.set_time("step", sequence=step)
        self._log_collisions()
        window = f", window {event[:-1]}" if event is not None else ""
        self.recording.log("log", rr.TextLog(f"collision {len(self._collisions)}{self.of} at ({pose.x}, {pose.y}), "
                                             f"heading {pose.heading}, speed {speed}{window}",
                                             level=rr.TextLogLevel.WARN))

    def _log_collisions(self) -> None:
        self.recording.log(self.world + "collisions", rr.Points2D(
            [centre(x, y) for x, y, _ in self._collisions], radii=0.35,
            colors=[SPEED_COLOURS[s] for _, _, s in self._collisions],
            labels=[f"speed {s}" for _, _, s in self._collisions]))

    def restate(self) -> None:
        """The map and the collisions so far again, at the latest step: a recording that rolled over to a new file
        (``RerunSink.roll_over``) starts with them."""
        if self._map is not None:
            self.map(*self._map)
        if self._collisions:
            self.recording.set_time("step", sequence=self._last_step)
            self._log_collisions()
            self.recording.reset_time()

    def training(self, step: int, started: bool, summary: str = "") -> None:
        self.recording.set_time("step", sequence=step)
        self.recording.log("log", rr.TextLog(("training started" if started else "training done") +
                                             (f": {summary}" if summary else ""), level=rr.TextLogLevel.INFO))

    def learnt(self, iteration: int, step: int, metrics: dict, loss: float, seconds: float, safe_events: int,
               collision_events: int, moves: int, both_outcomes: int = 0, tests: int = 0,
               tests_collided: int = 0) -> None:
        """One training phase's outcome, on both timelines; ``both_outcomes``: events met with both outcomes."""
        self.recording.set_time("step", sequence=step)
        self.recording.set_time("iteration", sequence=iteration)
        values = (metrics["precision"], metrics["recall"], metrics["accuracy"], metrics["misclassified"], loss,
                  seconds, safe_events, collision_events, moves, both_outcomes, tests, tests_collided)
        for entity, value in zip(SERIES, values):
            self.recording.log(entity, rr.Scalars(float(value)))
        self.recording.reset_time()

    def outcome_undecided(self) -> None:
        """The world showed that an event does not decide its outcome: the view's panels follow."""
        self.recording.send_blueprint(default_blueprint(outcome_decided=False))

    def reset(self, step: int) -> None:
        self.flush()
        self._trail.clear()
        self.recording.set_time("step", sequence=step)
        self.recording.log("log", rr.TextLog(f"reset{self.of} to the start", level=rr.TextLogLevel.DEBUG))

    def flush(self) -> None:
        buffer = self._buffer
        if not buffer.steps:
            return
        steps = rr.TimeColumn("step", sequence=buffer.steps)
        self.recording.send_columns(self.world + "uav", indexes=[steps], columns=rr.Points2D.columns(
            positions=buffer.positions, radii=[0.4] * len(buffer.steps), colors=[self.colour] * len(buffer.steps)))
        self.recording.send_columns(self.world + "heading", indexes=[steps], columns=rr.Arrows2D.columns(
            origins=buffer.positions, vectors=buffer.headings))
        self.recording.send_columns(self.world + "ray", indexes=[steps], columns=rr.Arrows2D.columns(
            origins=buffer.ray_origins, vectors=buffer.rays).partition([len(self.sensor_turns)] * len(buffer.steps)))
        for index, entity in enumerate(self.reading_entities):
            self.recording.send_columns(entity, indexes=[steps], columns=rr.Scalars.columns(
                scalars=[readings[index] for readings in buffer.readings]))
        if buffer.movers:
            self.recording.send_columns(self.world + "movers", indexes=[steps], columns=rr.Points2D.columns(
                positions=buffer.movers, radii=[0.45] * len(buffer.movers),
                colors=[MOVER_COLOUR] * len(buffer.movers)).partition(buffer.mover_counts))
        self.recording.send_columns(self.veto + "probability", indexes=[steps],
                                    columns=rr.Scalars.columns(scalars=buffer.probabilities))
        self.recording.set_time("step", sequence=self._last_step)
        self.recording.log(self.world + "trail", rr.LineStrips2D([list(self._trail)], colors=self.colour))
        self.recording.reset_time()
        self._buffer = _StepBuffer()

    def close(self) -> None:
        self.flush()
        self.recording.flush()
