"""The new worlds in the core: moving obstacles, several range sensors, noisy readings, and the world's truth."""

import math

import numpy as np
import pytest

from uav_grid_sim.grid import MapError, generate_map, parse_map
from uav_grid_sim.motion import Action
from uav_grid_sim.noise import NoiseModel
from uav_grid_sim.sensor import Sensor, parse_sensors
from uav_grid_sim.world import World

# The UAV at the start of the middle row facing east, nothing ahead for 8 cells
OPEN = "........\nS.......\n........\n"


def test_a_mover_stepping_into_the_path_of_a_forward_move_collides_with_it():
    # a patrol one row above the UAV's path, going south across it: it moves first, then the move is resolved
    world = World(parse_map(OPEN + "mover patrol 3 1 S 2\n"), speed=2)
    assert world.reading == 8                            # the reading says the way is clear ...
    assert world.collision_probability() == 1.0          # ... the truth knows the mover will be in it
    result = world.step(Action.FORWARD)
    assert result.collided and (result.pose.x, result.pose.y) == (0, 1)
    assert world.mover_cells == [(2, 1)]


def test_a_mover_never_moves_into_the_uav():
    world = World(parse_map(OPEN + "mover patrol 1 1 S 2\n"))       # its segment crosses the start cell
    world.step(Action.ROTATE_LEFT)
    assert world.mover_cells == [(0, 2)]                 # it waits above the UAV


def test_a_patrol_goes_back_and_forth_along_its_segment():
    world = World(parse_map(OPEN + "mover patrol 4 3 E 2\n"))
    cells = []
    for _ in range(8):
        world.step(Action.ROTATE_LEFT)
        cells.append(world.mover_cells[0][0])
    assert cells == [4, 5, 4, 3, 4, 5, 4, 3]
    world.reset()
    assert world.mover_cells == [(3, 0)]                 # a reset puts it back


def test_a_bounce_goes_straight_on_until_blocked_then_back():
    world = World(parse_map("#......#\nS.......\n........\n" + "mover bounce 5 1 E\n"))
    cells = []
    for _ in range(8):
        world.step(Action.ROTATE_LEFT)
        cells.append(world.mover_cells[0][0])
    assert cells == [5, 6, 5, 4, 3, 2, 1, 2]             # the obstacles at columns 1 and 8 turn it


@pytest.mark.parametrize("text", [
    # three random movers beside the path, two of them side by side, so one's options depend on where the other went
    OPEN + "mover random 2 1\nmover random 3 1\nmover random 3 3\n",
    # the first mover is too far to reach the path, but where it goes takes a cell the second might have gone to
    "........\n" * 3 + OPEN[9:] + "mover random 3 1\nmover random 3 3\n",
])
def test_the_exact_collision_probability_of_random_movers_matches_a_monte_carlo_estimate(text):
    world = World(parse_map(text), speed=3, seed=7)
    truth = world.collision_probability()
    assert 0.2 < truth < 0.9
    trials = 20_000
    collided = 0
    for _ in range(trials):
        world.reset()
        collided += world.step(Action.FORWARD).collided
    spread = math.sqrt(truth * (1 - truth) / trials)
    assert abs(collided / trials - truth) < 4 * spread, (collided / trials, truth)


def test_static_obstacles_make_the_truth_certain_and_far_movers_leave_it_zero():
    world = World(parse_map("S..#....\n" + "mover random 8 1\n"), speed=3)
    assert world.collision_probability() == 1.0
    world.set_speed(2)
    assert world.collision_probability() == 0.0          # the mover is 5 cells beyond the path's end


def test_every_sensor_reads_along_its_own_ray_and_sees_the_movers():
    sensors = parse_sensors("0,90,-90:1,180", 20)
    world = World(parse_map("........\n..S.....\n........\n" + "mover patrol 6 2 E 1\n"), sensors=sensors)
    assert world.readings == (3, 2, 1, 3)                # the mover 3 ahead, the edges, the 1-cell sensor capped
    assert [sensor.suffix for sensor in sensors] == ["", "_left_90", "_right_90", "_back"]


def test_noisy_readings_stay_in_range_and_the_truth_ignores_the_noise():
    text = generate_map(seed=3, mover_count=6, mover_kinds="patrol,bounce").to_text()
    sensors = parse_sensors("-45,0:12,45:6", 20)
    noisy = World(parse_map(text), sensors=sensors, noise=NoiseModel(2.0, 0.1, 0.1), seed=5)
    exact = World(parse_map(text), sensors=sensors, seed=5)
    differed = 0
    for step in range(3000):
        action = Action.FORWARD if step % 3 else Action(step % 2)
        assert noisy.collision_probability() == exact.collision_probability()
        before = noisy.step(action), exact.step(action)
        assert before[0].pose == before[1].pose and before[0].collided == before[1].collided
        assert noisy.mover_cells == exact.mover_cells
        assert all(1 <= reading <= sensor.max_range for reading, sensor in zip(noisy.readings, sensors))
        differed += noisy.readings != exact.readings
        if exact.crashed:
            noisy.reset(), exact.reset()
    assert differed > 1000


def test_a_random_map_places_its_movers_after_its_obstacles_and_writes_them_as_it_reads_them():
    with_movers = generate_map(seed=4, mover_count=16, mover_kinds="random,patrol,bounce")
    assert (with_movers.blocked == generate_map(seed=4).blocked).all()
    assert [mover.kind for mover in with_movers.movers[:3]] == ["random", "patrol", "bounce"]
    assert parse_map(with_movers.to_text()).movers == with_movers.movers


@pytest.mark.parametrize("text, message", [
    ("30", "angle 30 must be a multiple of 45"),
    ("0,45,45", "'45' duplicates '45': one sensor per angle"),
    ("0,-180,180", "'180' duplicates '-180'"),
    ("45,90", "no forward sensor; expected one at angle 0"),
    ("0:0", "range of the sensor at 0 degrees must be an integer from 1 to 1000 cells, got 0"),
    ("0,left", "'left' is not ANGLE or ANGLE:CELLS"),
])
def test_bad_sensors_are_refused_naming_the_value(text, message):
    with pytest.raises(ValueError, match=message):
        parse_sensors(text, 20)


@pytest.mark.parametrize("values, message", [
    ({"dropout": 1.5}, "dropout must be a number from 0 to 1, got 1.5"),
    ({"spurious": -0.1}, "spurious must be a number from 0 to 1, got -0.1"),
    ({"noise_sigma": -1.0}, "noise_sigma must be a number from 0 to 100, got -1.0"),
])
def test_bad_noise_is_refused_naming_the_value(values, message):
    with pytest.raises(ValueError, match=message):
        NoiseModel(**values)


@pytest.mark.parametrize("lines, message", [
    ("mover random 1 2\n", "line 4: the random mover starts on the start cell"),
    ("mover random 4 1\n", "line 4: the random mover starts on column 4, row 1, which is an obstacle"),
    ("mover patrol 2 1 E 3\n", "line 4: the patrol mover has its path through column 4, row 1, which is an obstacle"),
    ("mover patrol 2 3 W 3\n", "line 4: the patrol mover has its path through column 0, row 3, .* outside the map"),
    ("mover random 2 3\nmover bounce 2 3 N\n", "line 5: 'mover bounce 2 3 N' starts on the cell of the mover of line"),
    ("mover spin 2 3\n", "line 4: 'mover spin 2 3'; expected 'mover random COLUMN ROW'"),
    ("mover bounce 2 3 UP\n", "line 4: heading 'UP'; expected one of E NE N NW W SW S SE"),
    ("mover random 9 3\n", "line 4: column 9, row 3 is outside the 8 x 3 map"),
    ("mover random 2 3\n........\n", "line 5: '........' is a map row after the mover lines \\(from line 4\\)"),
    ("mover patrol 2 3 E 0\n", "line 4: a patrol's LENGTH must be 1 to 7 cells on this 8 x 3 map, got 0"),
    ("mover patrol 2 3 E 1000000\n", "line 4: a patrol's LENGTH must be 1 to 7 cells on this 8 x 3 map, got 1000000"),
    (f"mover patrol 2 3 E {10 ** 20}\n", f"line 4: a patrol's LENGTH must be 1 to 7 cells .* got {10 ** 20}"),
])
def test_bad_mover_lines_are_refused_in_one_line_naming_the_line(lines, message):
    with pytest.raises(MapError, match=message):
        parse_map("...#....\nS.......\n........\n" + lines, source="m.txt")


def test_a_map_row_after_a_mover_line_is_named_as_such_not_as_a_missing_start():
    with pytest.raises(MapError, match="line 3: 'S.......' is a map row after the mover lines \\(from line 2\\)"):
        parse_map("...#....\nmover random 2 1\nS.......\n", source="m.txt")


def test_more_movers_than_free_cells_are_refused():
    with pytest.raises(MapError, match="mover_count=600 is more than the 552 free cells"):
        generate_map(mover_count=600)
    with pytest.raises(MapError, match="mover_kinds: 'spin' is not a kind of mover"):
        generate_map(mover_count=1, mover_kinds="random,spin")


def test_the_paper_world_is_one_exact_forward_sensor_and_its_truth_is_the_paper_s_rule():
    world = World(generate_map(seed=0))
    assert world.sensors == (Sensor(0, 20),) and world.noise.exact and world.movers == []
    rng = np.random.default_rng(0)
    for step in range(3000):
        world.set_speed(1 + step % 3)
        assert world.collision_probability() == float(world.reading <= world.speed)
        if world.step(Action(int(rng.integers(3)))).collided:
            world.reset()
