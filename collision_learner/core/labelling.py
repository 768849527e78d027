"""Events and their outcomes from the world's steps as seen from outside it: a reading and a pose per step,
and collisions. The learner core labels every run with it, in process or over ROS, and a recorded run replays
through it.

A step glues onto the window only when it follows the previous one: the next step number, and a pose one
action away. A gap (a lost message), a reset or a restarted simulator starts the window over instead, filled with
that step's readings (a UAV that hovered there), so no event mixes readings from before and after it.
"""

from dataclasses import dataclass
from typing import Optional

from collision_learner.core.events import COLLISION, SAFE, Event, at_speed
from collision_learner.core.memory import EventMemory
from uav_grid_sim.motion import SPEEDS, Pose, one_action_apart
from uav_grid_sim.runs import ReadingWindow


def follows(last_number: int, last_pose: Pose, number: int, pose: Pose) -> bool:
    """Whether a step continues the run of the step before it: the next number, one action on."""
    return number == last_number + 1 and one_action_apart(last_pose, pose)


@dataclass(frozen=True)
class _Step:
    number: int
    pose: Pose
    event: Optional[Event]       # what a forward move from this step would be, if the window was full


class EventLabeller:
    def __init__(self, window_length: int, memory: EventMemory):
        self.window = ReadingWindow(window_length)
        self.memory = memory
        self._last = None
        self.moved_safely: Optional[Event] = None     # the event the last step labelled safe, if it did

    def step(self, number: int, readings: tuple, pose: Pose, speed: int, judging: bool = True) -> Optional[Event]:
        """The event of this step at ``speed`` (None when not ``judging``: while training; a run's first step fills
        the window). A forward move from the previous step that arrived labels the previous window safe at the speed
        it moved (``speed`` for the learner's own controller; any speed for another behind safety_filter)."""
        last = self._last
        continues = last is not None and follows(last.number, last.pose, number, pose)
        moved = next((speed for speed in SPEEDS if continues and pose == last.pose.advanced(speed)), None)
        self.moved_safely = at_speed(last.event, moved) if moved is not None and last.event is not None else None
        if self.moved_safely is not None:
            self.memory.store(self.moved_safely, SAFE)
        if continues:
            self.window.push(readings)
        else:       # a run's first step: as if it had hovered there, so a forward move is judged from the start
            self.window.fill(readings)
        event = self.window.event(speed) if judging else None
        self._last = _Step(number, pose, event)
        return event

    @property
    def last_event(self) -> Optional[Event]:
        """The event of the last step seen (None after a collision, or not judging)."""
        return self._last.event if self._last is not None else None

    @property
    def last_step(self) -> Optional[int]:
        """The number of the last step seen, or None after a collision."""
        return self._last.number if self._last is not None else None

    def collision(self, number: int, pose: Pose = None, speed: int = None) -> Optional[Event]:
        """Labels the previous step's window a collision at the collision's speed (the event's when not given) if
        the collision fits it: the step right after it and, when given, the pose the UAV stayed at. Returns the
        event, or None when the collision fits no known event (nothing is stored, and the run's window is kept)."""
        last = self._last
        if last is None or last.event is None or number != last.number + 1 \
                or (pose is not None and pose != last.pose) or (speed is not None and speed not in SPEEDS):
            return None
        self._last = None
        event = at_speed(last.event, speed) if speed is not None else last.event
        self.memory.store(event, COLLISION)
        return event
