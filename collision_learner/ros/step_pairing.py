"""``StepParts``: a step's odometry and its sensors' readings, which travel on topics of their own, put together
again by step. Duck-typed messages, no ROS import."""


class StepParts:
    """A step's odometry and each of its ``sensors`` readings travel on their own topics; ``add`` returns the steps
    whose parts are all in, in step order, as (step, readings in the sensors' order, odometry). Parts up to a step
    already handled are dropped: another part was lost, or they are duplicates, and they must not be glued to a
    later step. A step before the last one handled means the simulator started its clock over: what is pending from
    the old clock is dropped. ``incomplete`` holds the steps dropped with some of their readings in but not all
    (a sensor's message lost): they are refused, never labelled with readings missing."""

    def __init__(self, sensors: int = 1):
        self.sensors = sensors
        self._parts = {}              # step: [odometry, reading of sensor 0, 1, ...], None until in
        self._handled = None
        self.incomplete = []

    def add(self, step: int, reading=None, odometry=None, sensor: int = 0) -> list:
        if self._handled is not None and step <= self._handled:
            if step == self._handled:
                return []
            self._parts.clear()
            self._handled = None
        parts = self._parts.setdefault(step, [None] * (self.sensors + 1))
        if reading is not None:
            parts[1 + sensor] = reading
        if odometry is not None:
            parts[0] = odometry
        complete = sorted(s for s, held in self._parts.items() if all(part is not None for part in held))
        steps = [(s, tuple(self._parts[s][1:]), self._parts.pop(s)[0]) for s in complete]
        if steps:
            self._handled = steps[-1][0]
            for stale in [s for s in self._parts if s <= self._handled]:
                if any(part is not None for part in self._parts[stale][1:]):
                    self.incomplete.append(stale)
                del self._parts[stale]
        return steps
