"""``WalkController``: the decisions of the ``random_walk`` node, in plain Python. Each event the node sees (a
reading, a veto, a collision, the learner's status, a reset's answer, a timer) goes in; what to do comes out as
a list of effects, which the node carries out with ROS (publish, call, arm or cancel a timer, log).

A run starts with a reset and a full turn, which fills the learner's window; then each reading's action is
picked by ``policy.choose_action`` once its veto is in. It never moves forward without a veto answer for the
current reading: an answer for another step is stale, and one that does not come in time counts as a veto.
A forward move goes at the speed the veto answered for. After a collision it waits until the learner has
trained and reset the world; if, the phase over, nothing comes back, the world watchdog starts a new run.
"""

from dataclasses import dataclass
from typing import Optional

from collision_learner.core.policy import choose_action
from uav_grid_sim.motion import HEADING_COUNT, SPEEDS, Action
from uav_grid_sim.wire import Command


@dataclass(frozen=True)
class Send:
    command: Command
    step: int            # the reading it acts on


@dataclass(frozen=True)
class Warn:
    text: str
    kind: str = ""       # a throttled warning's kind: each kind is logged at most once in a while

    @property
    def throttled(self) -> bool:
        return bool(self.kind)


@dataclass(frozen=True)
class Timer:
    """Arm (``on``) or cancel one of the node's two watchdogs: ``veto`` (a reading waits for its veto) and
    ``world`` (a command or reset waits for a reading); arming an armed one restarts its countdown."""
    name: str
    on: bool


CALL_RESET = "call reset"          # ask the simulator for a new run; its answer goes to ``reset_answered``
WAIT_FOR_LEARNER = "wait for the learner"    # poll until the learner listens, then ``start``


class WalkController:
    def __init__(self, rng, obeyed):
        """``obeyed()``: whether vetoes come only from the learner this controller was given now."""
        self.rng, self.obeyed = rng, obeyed
        self.awaiting_reset = False     # after a collision, until the next run's first reading
        self.run_start_step = None      # readings before this step belong to an earlier run
        self.turns_left = 0
        self.current_step = None
        self.latest_step = None         # of any reading, even one that arrived before its run began
        self.acted_step = None
        self.vetoes = {}
        self.reset_pending = False      # a reset asked for by ``start``, not yet answered
        self.watching = {"veto": False, "world": False}

    def _timer(self, name: str, on: bool, restart: bool = False) -> list:
        """The effect that arms or cancels a watchdog, if that changes anything; ``restart`` arms an armed one
        again, so its countdown starts over."""
        if on == self.watching[name] and not (on and restart):
            return []
        self.watching[name] = on
        return [Timer(name, on)]

    def start(self) -> list:
        """The learner listens: the first run begins with a reset."""
        self.reset_pending = True
        return [*self._timer("world", True, restart=True), CALL_RESET]

    def reset_answered(self, first_step: int) -> list:
        """The answer to ``start``'s reset (one to a reset given up on is ignored)."""
        if not self.reset_pending:
            return []
        self.reset_pending = False
        effects = self._timer("world", False)
        self._begin_run(first_step)
        if self.latest_step is not None and self.latest_step >= self.run_start_step:
            self.current_step = self.latest_step     # the reset's reading came before the reply
        return effects + self._decide()

    def _begin_run(self, first_step: int) -> None:
        self.run_start_step, self.turns_left = first_step, HEADING_COUNT
        self.vetoes = {step: veto for step, veto in self.vetoes.items() if step >= first_step}

    def reading(self, step: int) -> list:
        if step == self.latest_step:
            return []        # a simulator at a step rate streams the same step again while nothing moves
        effects = []
        if self.latest_step is not None and step < self.latest_step and self.run_start_step is not None:
            effects.append(Warn(f"the simulator's clock went back from step {self.latest_step} to {step}: a "
                                f"restarted simulator, a new run"))
            self._begin_run(step)
        self.latest_step = step
        if self.run_start_step is not None and step >= self.run_start_step:
            effects += self._timer("world", False)
            self.awaiting_reset = False
            self.current_step = step
            effects += self._decide()
        return effects

    def veto(self, veto) -> list:
        """A SafetyVeto (anything with step, veto and speed)."""
        self.vetoes[veto.step] = veto
        return self._decide()

    def collision(self, step: int) -> list:
        if self.acted_step is None or step != self.acted_step + 1:
            return [Warn(f"ignored a collision at step {step}: it follows none of this controller's commands (the "
                         f"last was for step {self.acted_step})", kind="stray collision")]
        self.awaiting_reset = True       # the learner resets the world once it has trained
        self._begin_run(step + 1)        # and that reset starts the next run
        self.current_step = None
        return self._timer("world", False)

    def learner_status(self, training_or_finished: bool) -> list:
        """After a collision, the learner's phase over and no reading of the next run yet: the reset the learner
        sent may have been lost (a simulator restarted under it), so the world watchdog runs again."""
        if not self.awaiting_reset:
            return []
        return self._timer("world", not training_or_finished)

    def world_silent(self, seconds: float) -> list:
        """Nothing came back from a command or a reset: the simulator was killed (a restarted one is at its
        start with a new clock, and a request sent before it came is lost). A new run, once the learner listens."""
        effects = [*self._timer("world", False), *self._timer("veto", False),
                   Warn(f"no answer from the simulator in {seconds} s: starting a new run"), WAIT_FOR_LEARNER]
        self.awaiting_reset = self.reset_pending = False
        self.run_start_step = self.current_step = self.latest_step = self.acted_step = None
        self.vetoes.clear()
        return effects

    def veto_late(self) -> list:
        """The veto watchdog fired: the reading waiting for its veto is treated as vetoed."""
        effects = self._timer("veto", False)
        if self.current_step is not None and self.current_step != self.acted_step:
            effects.append(Warn(f"no veto for the reading of step {self.current_step}: not moving forward",
                                kind="late veto"))
            effects += self._act(True, self.current_step)
        return effects

    def _decide(self) -> list:
        """Act on the current reading once the learner has answered it (in lockstep, the turn waits too, so the
        learner's window holds every reading of the turn)."""
        step = self.current_step
        if step is None or step == self.acted_step:
            return []
        veto = self.vetoes.pop(step, None)
        if veto is None:
            return self._timer("veto", True)
        effects = []
        unusable = not veto.veto and veto.speed not in SPEEDS
        if unusable:
            effects.append(Warn(f"veto for step {step} allows forward at speed {veto.speed}, not 1, 2 or 3: not "
                                f"moving forward"))
        return effects + self._act(veto.veto or unusable or not self.obeyed(), step, veto.speed)

    def _act(self, vetoed: bool, step: int, speed: Optional[int] = None) -> list:
        """``speed``: the one the veto answered for (the learner follows the speed schedule)."""
        if self.turns_left:
            self.turns_left -= 1
            command = Command(Action.ROTATE_LEFT)
        else:
            action = choose_action(vetoed, self.rng)
            command = Command(action, speed if action == Action.FORWARD else None)
        self.acted_step = step
        return [*self._timer("veto", False), *self._timer("world", True, restart=True), Send(command, step)]
