"""``BringUp``: a managed node configured, then activated, as Nav2's lifecycle manager does, without trusting one
answer to come. A server that has not yet discovered its client's reply reader drops the answer after 100 ms
(rmw_fastrtps, ros2/ros2#1253), and so does a node's transition event to a manager it has not discovered yet: a
launched learner was once left unconfigured for good. So an unanswered request is followed, after ``timeout``,
by a question about the node's state, and the bring-up goes on from the state the node is in."""

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState

from uav_grid_sim.settings import Setting

ANSWER_TIMEOUT = Setting("transition_timeout", 2.0, "seconds without an answer to a transition request before the "
                         "node's state is asked (an answer can be lost while the two nodes discover each other)",
                         low=0.1, high=60.0)

STEPS = ((Transition.TRANSITION_CONFIGURE, "configure", State.PRIMARY_STATE_UNCONFIGURED,
          State.PRIMARY_STATE_INACTIVE),
         (Transition.TRANSITION_ACTIVATE, "activate", State.PRIMARY_STATE_INACTIVE, State.PRIMARY_STATE_ACTIVE))


class BringUp:
    """Brings ``target`` (a node's full name) up through ``step(now)``, called from a spin loop or a timer.
    ``done`` once it is active; ``refused``: the verb the node refused ("configure"), having said why itself."""

    def __init__(self, node, target: str, timeout: float):
        self.target, self.timeout = target, timeout
        self._change = node.create_client(ChangeState, f"{target}/change_state")
        self._get_state = node.create_client(GetState, f"{target}/get_state")
        self._step = 0
        self._answer = self._state = None        # the pending futures
        self._asked_at = 0.0
        self._after_refusal = False              # the state was asked for after a refusal
        self.refused = None

    @property
    def done(self) -> bool:
        return self._step == len(STEPS)

    @property
    def verb(self) -> str:
        """The transition under way."""
        return STEPS[min(self._step, len(STEPS) - 1)][1]

    def listening(self) -> bool:
        return self._change.service_is_ready()

    def step(self, now: float) -> None:
        if self.done or self.refused:
            return
        transition = STEPS[self._step][0]
        if self._state is not None:
            if self._state.done():
                self._judge(self._state.result().current_state.id, now)
            elif now - self._asked_at >= self.timeout:
                self._state = None                # that question's answer was lost too: asked again below
            return
        if self._answer is None:
            if self.listening():
                self._ask(transition, now)
        elif self._answer.done():
            if self._answer.result().success:
                self._next()
            else:                                 # refused, or asked again after it had already happened
                self._query(now, refused=True)
        elif now - self._asked_at >= self.timeout:
            self._query(now, refused=False)

    def _judge(self, state: int, now: float) -> None:
        transition, verb, start, goal = STEPS[self._step]
        self._state = None
        if state == State.PRIMARY_STATE_ACTIVE:
            self._step, self._answer = len(STEPS), None
        elif state == goal:
            self._next()
        elif state == start and self._after_refusal:
            self.refused = verb
        elif state == start:
            self._ask(transition, now)            # not answered, and not yet done: asked again
        else:                                     # in a transition still: its answer may yet come
            self._asked_at = now

    def _ask(self, transition: int, now: float) -> None:
        self._answer = self._change.call_async(ChangeState.Request(transition=Transition(id=transition)))
        self._asked_at = now

    def _query(self, now: float, refused: bool) -> None:
        self._state, self._after_refusal, self._asked_at = self._get_state.call_async(GetState.Request()), refused, now

    def _next(self) -> None:
        self._step += 1
        self._answer = self._state = None
