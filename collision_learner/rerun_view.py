"""The live view of a run in Rerun, for the in-process loop and the ``rerun_viz`` node alike (no ROS here).

Entities (timelines ``step`` and ``iteration``):
  world/obstacles (static image, a pixel a cell), world/start, world/uav (point), world/heading (arrow),
  world/ray (to the first blocked cell), world/trail (the last ``TRAIL_STEPS`` steps of the current run),
  world/collisions (every collision so far, coloured by speed); veto/probability per step;
  metrics/{precision,recall,accuracy}, errors/misclassified,
  training/{loss,seconds}, memory/{safe,collision}, movements/cumulative (Fig. 3) per collision learnt;
  log (collisions, training start and end, resets).
Per-step entities are buffered and sent as columns (``send_columns``) at every collision, reset, close
and every ``FLUSH_STEPS`` steps, because one ``log`` call a step is far slower (docs/design-notes.md).
"""

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from uav_grid_sim.motion import HEADING_VECTORS, Pose

APPLICATION_ID = "uav_collision_learning"
FLUSH_STEPS = 100
# a run of a learner that no longer collides never ends: its whole trail, logged at every flush, would grow
# the recording quadratically
TRAIL_STEPS = 500
SPEED_COLOURS = {1: (40, 160, 60), 2: (240, 160, 0), 3: (220, 30, 30)}
SERIES = ("metrics/precision", "metrics/recall", "metrics/accuracy", "errors/misclassified", "training/loss",
          "training/seconds", "memory/safe", "memory/collision", "movements/cumulative")


def default_blueprint() -> rrb.Blueprint:
    """The map on the left; learning curves, veto and the event log on the right."""
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial2DView(origin="world", name="map"),
        rrb.Vertical(
            rrb.Horizontal(rrb.TimeSeriesView(origin="metrics", name="PPV, TPR, ACC on the test set"),
                           rrb.TimeSeriesView(origin="errors", name="misclassified test events")),
            rrb.Horizontal(rrb.TimeSeriesView(origin="training", name="training"),
                           rrb.TimeSeriesView(origin="memory", name="memory")),
            rrb.Horizontal(rrb.TimeSeriesView(origin="movements", name="movements (Fig. 3)"),
                           rrb.TimeSeriesView(origin="veto", name="veto probability")),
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
    rays: list = field(default_factory=list)
    probabilities: list = field(default_factory=list)


class RunView:
    """What happened in a run, logged as it happens. Call ``close()`` to send the rest."""

    def __init__(self, recording: rr.RecordingStream):
        self.recording = recording
        self._buffer = _StepBuffer()
        self._trail = deque(maxlen=TRAIL_STEPS)
        self._collisions = []     # (x, y, speed)
        self._last_step = 0

    def map(self, blocked: np.ndarray, start: Pose = None) -> None:
        """The static map: ``blocked`` indexed [y, x] as in ``GridMap``; the start cell if known."""
        height = blocked.shape[0]
        # one pixel a cell, northern row first, moved up so that cell (x, y) covers the centre(x, y) logged
        self.recording.log("world/obstacles", rr.Image(np.where(blocked[::-1], 60, 235).astype(np.uint8),
                                                       color_model="L"), rr.Transform3D(translation=(0, -height, 0)),
                           static=True)
        if start is not None:
            self.recording.log("world/start", rr.Points2D([centre(start.x, start.y)], radii=0.3,
                                                          colors=(80, 80, 255)), static=True)

    def step(self, step: int, pose: Pose, reading: int, veto_probability: float = math.nan) -> None:
        """The UAV after step ``step``: pose, the reading ahead, and the veto's probability (NaN: not judged)."""
        dx, dy = HEADING_VECTORS[pose.heading]
        buffer = self._buffer
        buffer.steps.append(step)
        buffer.positions.append(centre(pose.x, pose.y))
        buffer.headings.append((dx * 0.8, -dy * 0.8))
        buffer.rays.append((dx * reading, -dy * reading))
        buffer.probabilities.append(veto_probability)
        self._trail.append(centre(pose.x, pose.y))
        self._last_step = step
        if len(buffer.steps) >= FLUSH_STEPS:
            self.flush()

    def collision(self, step: int, pose: Pose, speed: int, event: tuple = None) -> None:
        self.flush()
        self._collisions.append((pose.x, pose.y, speed))
        self.recording.set_time("step", sequence=step)
        self.recording.log("world/collisions", rr.Points2D(
            [centre(x, y) for x, y, _ in self._collisions], radii=0.35,
            colors=[SPEED_COLOURS[s] for _, _, s in self._collisions],
            labels=[f"speed {s}" for _, _, s in self._collisions]))
        window = f", window {event[:-1]}" if event is not None else ""
        self.recording.log("log", rr.TextLog(f"collision {len(self._collisions)} at ({pose.x}, {pose.y}), heading "
                                             f"{pose.heading}, speed {speed}{window}", level=rr.TextLogLevel.WARN))

    def training(self, step: int, started: bool, summary: str = "") -> None:
        self.recording.set_time("step", sequence=step)
        self.recording.log("log", rr.TextLog(("training started" if started else "training done") +
                                             (f": {summary}" if summary else ""), level=rr.TextLogLevel.INFO))

    def learnt(self, iteration: int, step: int, metrics: dict, loss: float, seconds: float, safe_events: int,
               collision_events: int, moves: int) -> None:
        """One training phase's outcome, on both timelines."""
        self.recording.set_time("step", sequence=step)
        self.recording.set_time("iteration", sequence=iteration)
        values = (metrics["precision"], metrics["recall"], metrics["accuracy"], metrics["misclassified"], loss,
                  seconds, safe_events, collision_events, moves)
        for entity, value in zip(SERIES, values):
            self.recording.log(entity, rr.Scalars(float(value)))
        self.recording.reset_time()

    def reset(self, step: int) -> None:
        self.flush()
        self._trail.clear()
        self.recording.set_time("step", sequence=step)
        self.recording.log("log", rr.TextLog("reset to the start", level=rr.TextLogLevel.DEBUG))

    def flush(self) -> None:
        buffer = self._buffer
        if not buffer.steps:
            return
        steps = rr.TimeColumn("step", sequence=buffer.steps)
        self.recording.send_columns("world/uav", indexes=[steps], columns=rr.Points2D.columns(
            positions=buffer.positions, radii=[0.4] * len(buffer.steps)))
        self.recording.send_columns("world/heading", indexes=[steps], columns=rr.Arrows2D.columns(
            origins=buffer.positions, vectors=buffer.headings))
        self.recording.send_columns("world/ray", indexes=[steps], columns=rr.Arrows2D.columns(
            origins=buffer.positions, vectors=buffer.rays))
        self.recording.send_columns("veto/probability", indexes=[steps],
                                    columns=rr.Scalars.columns(scalars=buffer.probabilities))
        self.recording.set_time("step", sequence=self._last_step)
        self.recording.log("world/trail", rr.LineStrips2D([list(self._trail)], colors=(120, 120, 255)))
        self.recording.reset_time()
        self._buffer = _StepBuffer()

    def close(self) -> None:
        self.flush()
        self.recording.flush()
