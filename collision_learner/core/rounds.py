"""The rounds a fleet's learner answers in, so that a fleet in lockstep learns the same thing run after run.

Each UAV waits for the learner's answer before it moves, so what it sends next (a step, or a collision) is one
delivery. The learner holds the deliveries until every UAV has sent one, then takes them all at once in UAV
order, whatever order the network brought them in: that is what ``self_learning.SelfLearner`` does in process.

A UAV that sends nothing for ``timeout`` seconds after its last answer (killed, restarted, or its controller
stopped) is left out of the rounds until it sends again, so the others never wait for it longer; before its
first delivery it is waited for that long after the fleet's first.
"""


class Rounds:
    def __init__(self, uavs: int, timeout: float):
        self.uavs, self.timeout = uavs, timeout
        self._deliveries = {uav: [] for uav in range(uavs)}
        self._answered = [None] * uavs     # when its last deliveries were answered; None: never yet
        self._first = None                 # when the fleet's first delivery came
        self.left_out = set()              # the UAVs the last round taken went on without

    def deliver(self, uav: int, delivery, now: float) -> None:
        if self._first is None:
            self._first = now
        self._deliveries[uav].append(delivery)

    def answered(self, uav: int, now: float) -> None:
        """Its deliveries were answered (or its world was reset): it is waited for again from ``now``."""
        self._answered[uav] = now

    def waiting_for(self, now: float) -> list:
        """The UAVs the round still waits for: no delivery yet, and not silent for ``timeout``."""
        return [uav for uav in range(self.uavs) if not self._deliveries[uav] and self._awaited(uav, now)]

    def _awaited(self, uav: int, now: float) -> bool:
        since = self._answered[uav] if self._answered[uav] is not None else self._first
        return since is not None and now - since < self.timeout

    def take(self, now: float) -> list:
        """The round's deliveries as (uav, delivery) in UAV order once nobody else is waited for, else []."""
        if self.waiting_for(now) or not any(self._deliveries.values()):
            return []
        taken = [(uav, delivery) for uav in range(self.uavs) for delivery in self._deliveries[uav]]
        self.left_out = {uav for uav, deliveries in self._deliveries.items() if not deliveries}
        for uav, deliveries in self._deliveries.items():
            if deliveries:
                self._answered[uav] = now       # its answer is on its way (after a training phase, perhaps)
                deliveries.clear()
        return taken
