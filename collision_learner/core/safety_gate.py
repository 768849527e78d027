"""``SafetyGate``: the decisions of the ``safety_filter`` node, in plain Python. It judges any controller's
commands against the learner's veto of the reading each command will act on, at the speed the command asks for.

- One command per reading: once a command has passed for a reading, the next one waits (held, the latest
  replacing an older one) until the world has stepped and the new reading's veto is in; so a burst of commands
  never passes on one judgement.
- A forward move passes only on a fresh veto (it and its reading at most ``veto_timeout`` old, in the filter's clock:
  grid_sim repeats an idle step's reading, and a live learner its answer, so an old veto means a silent learner)
  of the latest reading that allows forward at the move's speed, while only the given learner publishes vetoes. A
  forward move that arrives before its reading's veto waits for it; one that waits longer than ``veto_timeout`` is
  dropped.
- A command it cannot decode is dropped: it fails closed. A stop (an all-zero Twist) always passes.
- Disabled, it passes every command; in monitor-only mode it passes every command and says what it would have
  done. Either way its state says so.
"""

from dataclasses import dataclass
from typing import Optional

from uav_grid_sim.motion import Action

PASSED, HELD, DROPPED, WOULD_DROP = "passed", "held", "dropped", "would drop"


@dataclass(frozen=True)
class Verdict:
    action: str            # PASSED, HELD, DROPPED or WOULD_DROP (monitor-only: passed all the same)
    reason: str
    command: object = None     # the message to send on, for PASSED and WOULD_DROP
    step: Optional[int] = None  # the reading it was judged against


class SafetyGate:
    def __init__(self, veto_timeout: float, obeyed, obeyed_reason=lambda: "vetoes are not obeyed now"):
        """``obeyed()``: only the given learner publishes vetoes now; ``obeyed_reason()`` says why not."""
        self.veto_timeout, self.obeyed, self.obeyed_reason = veto_timeout, obeyed, obeyed_reason
        self.enabled, self.monitor_only = True, False
        self.latest_step = self.reading_time = None
        self.veto = self.veto_time = None  # the latest reading's veto, once it came, and when it last came
        self.passed_step = None          # the reading the last passed command acted on
        self.held = None                 # (message, action, speed, since): waiting for a fresh judgement
        self.passed = self.dropped = 0

    def reading(self, step: int, now: float) -> list:
        """A reading: a new step is what a held command waits for (a turn goes on it; a forward move waits for
        its veto)."""
        if step != self.latest_step:
            self.latest_step, self.veto = step, None
        self.reading_time = now
        return self._release(now)

    def answer(self, veto, now: float) -> list:
        """The learner's SafetyVeto; the verdicts of a command that waited for it."""
        if veto.step != self.latest_step:
            return []                    # for a reading that is not the latest: stale
        self.veto, self.veto_time = veto, now
        return self._release(now)

    def command(self, message, action: Optional[Action], speed: Optional[int], error: str, now: float) -> list:
        """A controller's command, decoded (``action``, ``speed``), or ``error``: why it could not be."""
        if not self.enabled:
            return [self._pass(message, "the filter is disabled")]
        if action is None:
            return [self._refuse(message, f"cannot decode it: {error}")]
        if self.monitor_only:
            return [self._judge_now(message, action, speed, now)]
        verdicts = self._drop_held("a newer command came while it waited")
        self.held = (message, action, speed, now)
        verdicts += self._release(now)
        if self.held is not None:
            waiting = "no reading yet" if self.latest_step is None else \
                f"a command passed for the reading of step {self.latest_step} already" \
                if self.latest_step == self.passed_step else f"no veto yet for the reading of step {self.latest_step}"
            verdicts.append(Verdict(HELD, f"held until the next judgement: {waiting}", step=self.latest_step))
        return verdicts

    def _judge_now(self, message, action: Action, speed: Optional[int], now: float) -> Verdict:
        """Monitor-only: what the filter would do with the command now, and the command passed all the same."""
        if self.latest_step is not None and self.latest_step == self.passed_step:
            return self._refuse(message, f"a command passed for the reading of step {self.latest_step} already")
        reason = self._forward_refusal(speed, now) if action == Action.FORWARD else None
        if reason == "waiting":
            reason = f"no veto yet for the reading of step {self.latest_step}"
        return self._refuse(message, reason) if reason else self._pass(message, "the veto allows it")

    def stop(self, message) -> list:
        """A stop always passes at once (it moves nothing), and replaces a command that waited."""
        dropped = self._drop_held("a stop came while it waited")
        self.passed += 1
        return dropped + [Verdict(PASSED, "a stop: the world does not step", message, self.latest_step)]

    def _drop_held(self, reason: str) -> list:
        """The held command dropped for one that replaces it: its verdict, or none if nothing waited."""
        if self.held is None:
            return []
        self.held = None
        self.dropped += 1
        return [Verdict(DROPPED, reason, step=self.latest_step)]

    def tick(self, now: float) -> list:
        """A held command that waited longer than ``veto_timeout`` is dropped."""
        if self.held is not None and now - self.held[3] > self.veto_timeout:
            message = self.held[0]
            self.held = None
            return [self._refuse(message, f"no fresh judgement for it within veto_timeout ({self.veto_timeout} s)")]
        return []

    def _release(self, now: float) -> list:
        """The held command judged, if its reading's judgement is in."""
        if self.held is None:
            return []
        message, action, speed, _ = self.held
        if self.latest_step is None or self.latest_step == self.passed_step:
            return []                    # no reading yet, or the world has not stepped since the last command
        if action != Action.FORWARD:
            self.held = None
            return [self._pass(message, "a turn")]
        reason = self._forward_refusal(speed, now)
        if reason == "waiting":
            return []
        self.held = None
        return [self._refuse(message, reason) if reason else self._pass(message, "the veto allows it")]

    def _forward_refusal(self, speed: int, now: float) -> Optional[str]:
        """Why a forward move at ``speed`` may not go now, "waiting" for its veto, or None if it may."""
        if self.latest_step is None:
            return "no reading yet"
        if self.latest_step == 0:
            return ("step 0 is the simulator's state before any run, which the learner does not judge: a turn (or a "
                    "reset) starts the run, and forward moves are judged from its first reading")
        if now - self.reading_time > self.veto_timeout:
            return f"the latest reading (step {self.latest_step}) is older than veto_timeout ({self.veto_timeout} s)"
        veto = self.veto
        if veto is None:
            return "waiting"
        if now - self.veto_time > self.veto_timeout:
            return f"the veto of step {veto.step} is older than veto_timeout ({self.veto_timeout} s): the learner " \
                   f"has not answered the reading since"
        if not self.obeyed():
            return self.obeyed_reason()
        if len(veto.veto_at_speed) != 3:
            return f"the veto of step {veto.step} has no answer for each speed (the window still fills, or a phase " \
                   f"trains)"
        if veto.veto_at_speed[speed - 1]:
            return f"the learner vetoes forward at speed {speed} at step {veto.step} (collision probability " \
                   f"{veto.probability_at_speed[speed - 1]:.2f})"
        return None

    def _pass(self, message, reason: str) -> Verdict:
        self.passed += 1
        self.passed_step = self.latest_step
        return Verdict(PASSED, reason, message, self.latest_step)

    def _refuse(self, message, reason: str) -> Verdict:
        if self.monitor_only:
            self.passed += 1
            self.passed_step = self.latest_step
            return Verdict(WOULD_DROP, reason, message, self.latest_step)
        self.dropped += 1
        return Verdict(DROPPED, reason, step=self.latest_step)
