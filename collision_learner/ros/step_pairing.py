"""``StepHalves``: a step's reading and odometry, which travel on two topics, paired again by step. Duck-typed
messages, no ROS import."""


class StepHalves:
    """A step's reading and odometry travel on two topics; ``add`` returns the steps whose halves are both
    in, in step order, as (step, reading, odometry). Halves up to a step already handled are dropped:
    their other half was lost, or they are duplicates, and they must not be glued to a later step. A step
    before the last one handled means the simulator started its clock over: what is pending from the old
    clock is dropped."""

    def __init__(self):
        self._readings, self._odometry = {}, {}
        self._handled = None

    def add(self, step: int, reading=None, odometry=None) -> list:
        if self._handled is not None and step <= self._handled:
            if step == self._handled:
                return []
            self._readings.clear()
            self._odometry.clear()
            self._handled = None
        if reading is not None:
            self._readings[step] = reading
        if odometry is not None:
            self._odometry[step] = odometry
        complete = sorted(s for s in self._readings if s in self._odometry)
        steps = [(s, self._readings.pop(s), self._odometry.pop(s)) for s in complete]
        if steps:
            self._handled = steps[-1][0]
            for pending in (self._readings, self._odometry):
                for stale in [s for s in pending if s <= self._handled]:
                    del pending[stale]
        return steps
