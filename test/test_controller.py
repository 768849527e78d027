"""The random_walk node's decisions (``controller.WalkController``), transition by transition, without ROS."""

from types import SimpleNamespace

import numpy as np

from collision_learner.core.controller import CALL_RESET, WAIT_FOR_LEARNER, Send, Timer, WalkController, Warn
from uav_grid_sim.motion import HEADING_COUNT, Action


def veto(step: int, vetoed: bool, speed: int = 2):
    return SimpleNamespace(step=step, veto=vetoed, speed=speed)


def controller(obeyed: bool = True) -> WalkController:
    return WalkController(np.random.default_rng(0), lambda: obeyed)


def sends(effects: list) -> list:
    return [effect for effect in effects if isinstance(effect, Send)]


def in_a_run(first_step: int = 5, obeyed: bool = True) -> WalkController:
    """A controller past its run's full turn, waiting at the reading of step first_step + HEADING_COUNT."""
    walk = controller(obeyed)
    assert walk.start() == [Timer("world", True), CALL_RESET]
    walk.reset_answered(first_step)
    for step in range(first_step, first_step + HEADING_COUNT):
        walk.reading(step)
        assert sends(walk.veto(veto(step, False)))[0].command.action == Action.ROTATE_LEFT
    return walk


def test_a_run_starts_with_a_reset_and_a_full_turn_each_waiting_for_its_veto():
    walk = controller()
    walk.start()
    assert walk.reset_answered(5) == [Timer("world", False)]         # no reading yet: nothing to act on
    assert walk.reading(5) == [Timer("veto", True)]                   # the reading waits for its veto
    effects = walk.veto(veto(5, True))
    assert effects == [Timer("veto", False), Timer("world", True), Send(effects[-1].command, 5)]
    assert effects[-1].command.action == Action.ROTATE_LEFT and walk.turns_left == HEADING_COUNT - 1


def test_a_reading_that_came_before_the_reset_answer_is_acted_on():
    walk = controller()
    walk.start()
    walk.reading(7)
    effects = walk.reset_answered(7)
    assert effects == [Timer("world", False), Timer("veto", True)] and walk.current_step == 7


def test_a_reset_answer_nobody_waits_for_is_ignored():
    walk = controller()
    assert walk.reset_answered(3) == [] and walk.run_start_step is None


def test_after_the_turn_forward_goes_at_the_vetos_speed_and_never_twice_for_one_reading():
    walk = in_a_run()
    step = 5 + HEADING_COUNT
    walk.reading(step)
    actions = []
    for attempt in range(40):        # the same reading, allowed again and again: one action only
        walk.veto(veto(step, False, speed=3))
        sent = sends(walk.veto(veto(step, False, speed=3)))
        assert not sent
        actions.append(walk.acted_step)
    assert set(actions) == {step}
    forward = [sends(walk.reading(s) + walk.veto(veto(s, False, speed=3)))[0].command
               for s in range(step + 1, step + 60)]
    assert {c.speed for c in forward if c.action == Action.FORWARD} == {3}
    assert any(c.action == Action.FORWARD for c in forward)


def test_a_vetoed_reading_never_moves_forward():
    walk = in_a_run()
    commands = [sends(walk.reading(s) + walk.veto(veto(s, True)))[0].command for s in range(13, 113)]
    assert all(c.action != Action.FORWARD for c in commands)


def test_vetoes_from_a_node_not_obeyed_forbid_forward():
    walk = in_a_run(obeyed=False)
    commands = [sends(walk.reading(s) + walk.veto(veto(s, False)))[0].command for s in range(13, 113)]
    assert all(c.action != Action.FORWARD for c in commands)


def test_a_veto_for_another_step_is_stale_and_a_late_veto_counts_as_one():
    walk = in_a_run()
    walk.veto(veto(12, False))                  # for a reading already acted on
    assert walk.reading(13) == [Timer("world", False), Timer("veto", True)]
    assert not sends(walk.veto(veto(14, False)))
    effects = walk.veto_late()
    assert effects[0] == Timer("veto", False) and isinstance(effects[1], Warn)
    assert sends(effects)[0].command.action != Action.FORWARD and walk.acted_step == 13


def test_an_allowed_forward_at_a_speed_outside_one_to_three_is_not_taken():
    walk = in_a_run()
    walk.reading(13)
    effects = walk.veto(veto(13, False, speed=7))
    assert isinstance(effects[0], Warn) and "speed 7" in effects[0].text


def test_a_collision_of_its_own_command_waits_for_the_learners_reset():
    walk = in_a_run()
    walk.reading(13)
    walk.veto(veto(13, False))
    assert walk.collision(14) == [Timer("world", False)] and walk.awaiting_reset
    assert walk.learner_status(training_or_finished=True) == []
    # the phase is over and no reading came: the world watchdog runs again, once
    assert walk.learner_status(training_or_finished=False) == [Timer("world", True)]
    assert walk.learner_status(training_or_finished=False) == []
    assert walk.reading(15) == [Timer("world", False), Timer("veto", True)] and not walk.awaiting_reset
    assert walk.turns_left == HEADING_COUNT


def test_a_collision_that_follows_none_of_its_commands_is_ignored():
    walk = in_a_run()
    effects = walk.collision(40)
    assert len(effects) == 1 and effects[0].throttled and "ignored a collision at step 40" in effects[0].text
    assert not walk.awaiting_reset


def test_a_silent_world_starts_over_and_a_clock_that_goes_back_is_a_new_run():
    walk = in_a_run()
    effects = walk.world_silent(5.0)
    assert effects[-1] == WAIT_FOR_LEARNER and walk.run_start_step is None and walk.acted_step is None
    restarted = in_a_run(first_step=30)
    effects = restarted.reading(2)
    assert isinstance(effects[0], Warn) and "went back from step 37 to 2" in effects[0].text
    assert restarted.run_start_step == 2 and restarted.turns_left == HEADING_COUNT


def test_a_repeated_reading_of_a_streaming_simulator_changes_nothing():
    walk = in_a_run()
    walk.reading(13)
    assert walk.reading(13) == []
