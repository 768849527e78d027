"""The safety filter's decisions (``safety_gate.SafetyGate``), without ROS."""

from types import SimpleNamespace

from collision_learner.core.safety_gate import DROPPED, HELD, PASSED, WOULD_DROP, SafetyGate
from uav_grid_sim.motion import Action

TIMEOUT = 0.5
FORWARD, LEFT = Action.FORWARD, Action.ROTATE_LEFT


def veto(step: int, at_speed=(False, False, False), speed: int = 1):
    return SimpleNamespace(step=step, veto=at_speed[speed - 1], speed=speed, veto_at_speed=list(at_speed),
                           probability_at_speed=[0.9 if vetoed else 0.1 for vetoed in at_speed])


def gate(obeyed: bool = True) -> SafetyGate:
    return SafetyGate(TIMEOUT, lambda: obeyed, lambda: "/intruder publishes vetoes")


def actions(verdicts: list) -> list:
    return [verdict.action for verdict in verdicts]


def test_a_forward_move_is_judged_at_its_own_speed_not_the_learners():
    filter_ = gate()
    filter_.reading(5, now=0.0)
    filter_.answer(veto(5, at_speed=(False, True, True), speed=3), now=0.0)   # the learner's run is at speed 3
    assert actions(filter_.command("f1", FORWARD, 1, "", now=0.0)) == [PASSED]
    filter_.reading(6, now=0.1)
    filter_.answer(veto(6, at_speed=(False, True, True), speed=3), now=0.1)
    verdicts = filter_.command("f3", FORWARD, 3, "", now=0.1)
    assert actions(verdicts) == [DROPPED] and "at speed 3" in verdicts[0].reason


def test_a_burst_passes_one_command_per_reading_and_holds_the_latest_of_the_rest():
    filter_ = gate()
    filter_.reading(5, now=0.0)
    filter_.answer(veto(5), now=0.0)
    assert actions(filter_.command("a", FORWARD, 1, "", now=0.0)) == [PASSED]
    assert actions(filter_.command("b", FORWARD, 2, "", now=0.0)) == [HELD]
    assert actions(filter_.command("c", FORWARD, 3, "", now=0.0)) == [DROPPED, HELD]     # b replaced by c
    assert filter_.answer(veto(5), now=0.0) == []          # the same reading answered again: no new judgement
    filter_.reading(6, now=0.1)                            # the world stepped: c waits for step 6's veto
    released = filter_.answer(veto(6, at_speed=(False, False, True)), now=0.1)
    assert actions(released) == [DROPPED] and released[0].step == 6     # judged against step 6, at speed 3
    assert (filter_.passed, filter_.dropped) == (1, 2)


def test_a_command_before_its_readings_veto_waits_for_it_and_then_for_no_longer_than_the_timeout():
    filter_ = gate()
    filter_.reading(5, now=0.0)
    assert actions(filter_.command("f", FORWARD, 2, "", now=0.0)) == [HELD]
    released = filter_.answer(veto(5), now=0.1)
    assert actions(released) == [PASSED] and released[0].command == "f"
    filter_.reading(6, now=0.2)
    filter_.command("g", FORWARD, 2, "", now=0.2)
    assert filter_.tick(now=0.2 + TIMEOUT / 2) == []
    expired = filter_.tick(now=0.3 + TIMEOUT)
    assert actions(expired) == [DROPPED] and "veto_timeout" in expired[0].reason


def test_a_stale_reading_and_no_reading_block_forward_but_not_turns():
    filter_ = gate()
    held = filter_.command("f", FORWARD, 1, "", now=0.0)
    assert actions(held) == [HELD] and "no reading yet" in held[-1].reason
    assert actions(filter_.tick(now=TIMEOUT + 0.1)) == [DROPPED]
    filter_.reading(5, now=0.0)
    filter_.answer(veto(5), now=0.0)
    stale = filter_.command("f", FORWARD, 1, "", now=TIMEOUT + 0.1)
    assert actions(stale) == [DROPPED] and "older than veto_timeout" in stale[0].reason
    assert actions(filter_.command("l", LEFT, None, "", now=TIMEOUT + 0.1)) == [PASSED]


def test_what_it_cannot_decode_is_dropped_and_another_publisher_of_vetoes_forbids_forward():
    filter_ = gate(obeyed=False)
    dropped = filter_.command("x", None, None, "cmd_vel linear.x=0.5 is not 1, 2 or 3 cells", now=0.0)
    assert actions(dropped) == [DROPPED] and "cannot decode it" in dropped[0].reason
    filter_.reading(5, now=0.0)
    filter_.answer(veto(5), now=0.0)
    refused = filter_.command("f", FORWARD, 1, "", now=0.0)
    assert actions(refused) == [DROPPED] and refused[0].reason == "/intruder publishes vetoes"


def test_a_veto_with_no_answer_per_speed_forbids_forward():
    filter_ = gate()
    filter_.reading(5, now=0.0)
    filter_.answer(SimpleNamespace(step=5, veto=True, speed=1, veto_at_speed=[], probability_at_speed=[]), now=0.0)
    assert actions(filter_.command("f", FORWARD, 1, "", now=0.0)) == [DROPPED]


def test_disabled_it_passes_everything_and_monitor_only_passes_everything_saying_what_it_would_drop():
    filter_ = gate()
    filter_.enabled = False
    assert actions(filter_.command("f", FORWARD, 3, "", now=0.0)) == [PASSED]
    assert actions(filter_.command("x", None, None, "all zero", now=0.0)) == [PASSED]
    filter_.enabled, filter_.monitor_only = True, True
    filter_.reading(5, now=0.0)
    filter_.answer(veto(5, at_speed=(True, True, True)), now=0.0)
    verdicts = filter_.command("f", FORWARD, 1, "", now=0.0)
    assert actions(verdicts) == [WOULD_DROP] and verdicts[0].command == "f"


def test_a_stop_passes_at_once_and_replaces_a_command_that_waited():
    filter_ = gate()
    filter_.reading(5, now=0.0)
    filter_.command("f", FORWARD, 1, "", now=0.0)          # waits for step 5's veto
    verdicts = filter_.stop("stop")
    assert actions(verdicts) == [DROPPED, PASSED] and verdicts[-1].command == "stop" and filter_.held is None


def test_before_any_reading_commands_wait_for_one_and_a_turn_goes_on_the_reading_itself():
    filter_ = gate()
    assert actions(filter_.command("l", LEFT, None, "", now=0.0)) == [HELD]
    assert actions(filter_.command("r", LEFT, None, "", now=0.0)) == [DROPPED, HELD]    # the latest replaces it
    released = filter_.reading(0, now=0.1)
    assert actions(released) == [PASSED] and released[0].command == "r" and released[0].step == 0
    assert actions(filter_.command("l", LEFT, None, "", now=0.1)) == [HELD]             # one per reading


def test_a_veto_the_learner_stopped_repeating_passes_no_forward_move_though_the_reading_is_repeated():
    """grid_sim repeats an idle step's reading and a live learner its veto; a silent learner's veto grows old."""
    filter_ = gate()
    filter_.reading(5, now=0.0)
    filter_.answer(veto(5), now=0.0)
    filter_.reading(5, now=2 * TIMEOUT)                    # repeated: the learner answered no more
    verdicts = filter_.command("f", FORWARD, 1, "", now=2 * TIMEOUT)
    assert actions(verdicts) == [DROPPED] and "the veto of step 5 is older than veto_timeout" in verdicts[0].reason
    filter_.reading(5, now=3 * TIMEOUT)
    filter_.answer(veto(5), now=3 * TIMEOUT)               # the learner repeats its answer again
    assert actions(filter_.command("g", FORWARD, 1, "", now=3 * TIMEOUT)) == [PASSED]


def test_a_forward_move_on_step_0_is_dropped_at_once_saying_a_turn_starts_the_run():
    """Step 0 is grid_sim's state before any run: the learner never judges it, so waiting for its veto would only
    end in a timeout that says nothing of why."""
    filter_ = gate()
    filter_.reading(0, now=0.0)
    dropped = filter_.command("f", FORWARD, 1, "", now=0.0)
    assert actions(dropped) == [DROPPED] and "step 0 is the simulator's state before any run" in dropped[0].reason
    assert actions(filter_.command("l", LEFT, None, "", now=0.0)) == [PASSED]
