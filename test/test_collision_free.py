"""The collision-free bar of bench/peers.py: each agent's check walks against its own ideal's."""

from collections import Counter

import numpy as np
import pytest

from collision_learner.core.policy import choose_action
from collision_learner.core.self_learning import walk
from collision_learner.evaluation.collision_free import GREEDY, VETOING, CollisionFreeCheck, Walker, events_on_map
from uav_grid_sim.grid import generate_map, parse_map
from uav_grid_sim.motion import SPEEDS, Action
from uav_grid_sim.world import World

STEPS = 3_000


@pytest.fixture(scope="module")
def bar():
    return CollisionFreeCheck(World(generate_map(seed=0)), 3, seed=7, steps=STEPS)


def perfect(bar, kind):
    if kind == VETOING:
        return Walker(VETOING, ~bar.safe)
    return Walker(GREEDY, np.full(len(bar.keys), Action.ROTATE_RIGHT)).ideal(bar.safe)


def most_met_event(bar, speed: int, collides: bool) -> int:
    """The row of the collision (or safe) event a walk with the true veto meets most often at this speed."""
    met = Counter()

    def decide(event, rng):
        met[event] += 1
        return choose_action(not bar.safe[bar.row_of[event]], rng)
    walk(bar.world, 3, speed, STEPS, decide, np.random.default_rng(0))
    return bar.row_of[next(event for event, _ in met.most_common() if bar.safe[bar.row_of[event]] != collides)]


@pytest.mark.parametrize("kind", [VETOING, GREEDY])
def test_an_agent_right_on_every_event_walks_exactly_its_ideals_walk(bar, kind):
    verdict = bar.check(perfect(bar, kind))
    assert verdict.collision_free
    assert [check.forward_kept for check in verdict.speeds] == [1.0] * len(SPEEDS)
    assert all(check.agent == check.ideal for check in verdict.speeds)


@pytest.mark.parametrize("kind", [VETOING, GREEDY])
def test_an_agent_that_only_turns_is_not_collision_free(bar, kind):
    turner = Walker(VETOING, np.ones(len(bar.keys), dtype=bool)) if kind == VETOING else \
        Walker(GREEDY, np.full(len(bar.keys), Action.ROTATE_LEFT))
    verdict = bar.check(turner)
    assert not verdict.collision_free
    assert verdict.speeds[0].agent.collisions == 0 and verdict.speeds[0].agent.forward_moves == 0
    assert verdict.speeds[0].ideal.forward_moves > 0


@pytest.mark.parametrize("kind", [VETOING, GREEDY])
def test_an_agent_that_drives_into_one_collision_event_is_not_collision_free(bar, kind):
    """Checked right after a passing check, so a walk reused from it would hide the change."""
    agent = perfect(bar, kind)
    assert bar.check(agent).collision_free
    row = most_met_event(bar, SPEEDS[0], collides=True)
    table = agent.table.copy()
    table[row] = False if kind == VETOING else Action.FORWARD
    verdict = bar.check(Walker(kind, table))
    assert not verdict.collision_free
    assert verdict.speeds[-1].agent.collisions == 1 and verdict.speeds[-1].ideal is None
    assert bar.wrong(Walker(kind, table)) == (1, 1)


def test_an_agent_that_forbids_forward_a_little_too_often_keeps_most_of_its_ideals_forward_moves(bar):
    """Vetoing the safe events with the newest reading one above the speed: cautious, so it passes or fails
    on how many forward moves that costs, not on luck."""
    cautious = ~bar.safe | (bar.events[:, -2] == bar.events[:, -1] + 1)
    verdict = bar.check(Walker(VETOING, cautious))
    assert all(check.agent.collisions == 0 for check in verdict.speeds)
    assert all(check.forward_kept < 1.0 for check in verdict.speeds)
    assert verdict.collision_free == all(check.forward_kept >= 0.9 for check in verdict.speeds)


def test_wrong_decisions_off_the_map_do_not_change_the_walk(bar):
    """Forward forbidden on every safe event no walk on the map meets: wrong on thousands of test events, right
    on the map, and the same walk as the ideal's."""
    table = ~bar.safe | ~bar.on_map
    wrong_on_all, wrong_on_map = bar.wrong(Walker(VETOING, table))
    assert wrong_on_all > 1000 and wrong_on_map == 0
    verdict = bar.check(Walker(VETOING, table))
    assert verdict.collision_free and verdict.forward_kept == 1.0


def test_the_events_of_a_map_are_those_a_long_walk_meets():
    grid = parse_map("#######\n#.....#\n#.#...#\n#..S..#\n#.....#\n#######\n")
    world = World(grid, max_range=5)
    on_map = set(map(tuple, events_on_map(world, 3).tolist()))
    met = set()

    def decide(event, rng):
        met.add(event)
        return choose_action(event[-2] <= event[-1], rng)
    for speed in SPEEDS:
        walk(world, 3, speed, 50_000, decide, np.random.default_rng(speed))
    assert met == on_map


def test_a_reused_walk_is_the_walk_a_fresh_check_makes(bar):
    """Checks of one run reuse a walk whose decisions did not change on the events it met: for agents that
    differ on an event the walks meet, and on one they never meet, the verdicts are those of a fresh check."""
    truth = ~bar.safe
    met_safe = most_met_event(bar, SPEEDS[-1], collides=False)
    never_met = int(np.flatnonzero(bar.safe & ~bar.on_map)[0])
    agents = [truth]
    for row in (met_safe, never_met):
        agents.append(truth.copy())
        agents[-1][row] = True
    verdicts = []
    for table in agents:
        verdicts.append(bar.check(Walker(VETOING, table)))
        fresh = CollisionFreeCheck(bar.world, 3, seed=bar.seed, steps=STEPS)
        assert verdicts[-1] == fresh.check(Walker(VETOING, table))
    assert verdicts[1] != verdicts[0] and verdicts[2] == verdicts[0]
