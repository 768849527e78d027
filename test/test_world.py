import textwrap

import numpy as np
import pytest

from uav_grid_sim.grid import MapError, generate_map, load_map, parse_map
from uav_grid_sim.motion import Action, Pose
from uav_grid_sim.sensor import range_reading
from uav_grid_sim.world import World

E, NE, N, NW, W, SW, S, SE = range(8)


def test_text_map_rows_run_north_to_south(box_map):
    assert (box_map.width, box_map.height) == (7, 5)
    assert box_map.start == Pose(1, 1, E)
    assert box_map.to_text().splitlines()[3] == ".S....."


def test_border_counts_as_blocked(box_map):
    # From (1, 1): 6 cells to the east edge, 4 to the north edge, 2 to the west and south edges.
    readings = {heading: range_reading(box_map, 1, 1, heading, 20) for heading in range(8)}
    assert readings == {E: 6, N: 4, W: 2, S: 2, NE: 4, NW: 2, SW: 2, SE: 2}


def test_reading_is_capped_at_max_range(box_map):
    assert range_reading(box_map, 1, 1, E, 3) == 3
    assert range_reading(box_map, 1, 1, E, 6) == 6
    assert range_reading(box_map, 1, 1, W, 1) == 1


def test_diagonal_ray_checks_one_cell_in_x_and_y_per_step():
    grid = parse_map(textwrap.dedent("""\
        .....
        ...#.
        .....
        .S...
        .....
    """))
    assert range_reading(grid, 1, 1, NE, 20) == 2     # (3, 3) is the obstacle
    # Passing between two diagonal neighbours is allowed: only cells on the diagonal matter.
    squeezed = parse_map(".....\n.....\n.#...\n.S#..\n.....\n")
    assert range_reading(squeezed, 1, 1, NE, 20) == 4  # (1, 2) and (2, 1) are blocked, (5, 5) is outside


@pytest.mark.parametrize("speed", [1, 2, 3])
def test_forward_collides_exactly_when_reading_at_most_speed(speed):
    row = "S" + "." * 9        # 10 cells wide, 1 high: the east edge is 10 cells ahead
    world = World(parse_map(row), speed=speed)
    x = 0
    while True:
        before = world.reading
        assert before == 10 - x
        result = world.step(Action.FORWARD)
        if before <= speed:
            assert result.collided and result.pose.x == x   # stays where it was
            break
        x += speed
        assert not result.collided and result.pose == Pose(x, 0, E)
    with pytest.raises(RuntimeError, match="reset"):
        world.step(Action.ROTATE_LEFT)
    assert world.reset() == (10,) and not world.crashed


def test_diagonal_forward_moves_speed_cells_in_x_and_y(box_map):
    world = World(box_map, speed=2)
    world.step(Action.ROTATE_LEFT)                       # NE
    result = world.step(Action.FORWARD)                  # reading 4 > 2
    assert result.pose == Pose(3, 3, NE) and not result.collided
    assert result.readings == (2,)                       # (4, 4) free, (5, 5) outside the 5-row grid
    assert world.step(Action.FORWARD).collided


def test_rotations_turn_45_degrees_and_wrap(box_map):
    world = World(box_map)
    assert [world.step(Action.ROTATE_RIGHT).pose.heading for _ in range(3)] == [SE, S, SW]
    assert [world.step(Action.ROTATE_LEFT).pose.heading for _ in range(4)] == [S, SE, E, NE]


def test_speed_outside_one_to_three_is_refused(box_map):
    with pytest.raises(ValueError, match="speed must be one of"):
        World(box_map, speed=4)


def test_generated_map_is_seeded_and_keeps_start_neighbourhood_free():
    first, again, other = generate_map(seed=3), generate_map(seed=3), generate_map(seed=4)
    assert np.array_equal(first.blocked, again.blocked)
    assert not np.array_equal(first.blocked, other.blocked)
    x, y = first.start.x, first.start.y
    assert not first.blocked[y - 1:y + 2, x - 1:x + 2].any()
    assert first.blocked.sum() >= 8     # 8 obstacles of at least one cell each


@pytest.mark.parametrize("kwargs, message", [
    ({"width": 0}, "width must be an integer from 3 to 1000, got 0"),
    ({"obstacle_count": -1}, "obstacle_count must be an integer from 0 to 10000, got -1"),
    ({"min_size": 5, "max_size": 2}, "min_size \\(5\\) must not exceed max_size \\(2\\)"),
    ({"width": 5, "height": 5, "obstacle_count": 50}, "could place only"),
])
def test_bad_map_parameters_are_named(kwargs, message):
    with pytest.raises(MapError, match=message):
        generate_map(**kwargs)


@pytest.mark.parametrize("text, message", [
    ("", "no rows"),
    ("....\n....\n", "found 0 start cells"),
    ("S..S\n", "found 2 start cells"),
    ("S...\n...\n", "row 2 has 3 cells, expected 4"),
    ("S.x.\n", "row 1, column 3 holds 'x'"),
])
def test_bad_map_text_is_named(text, message):
    with pytest.raises(MapError, match=message):
        parse_map(text)


def test_map_file_round_trips_and_unreadable_file_is_named(tmp_path):
    grid = generate_map(seed=1)
    path = tmp_path / "map.txt"
    path.write_text(grid.to_text())
    loaded = load_map(path)
    assert np.array_equal(loaded.blocked, grid.blocked) and loaded.start == grid.start
    with pytest.raises(MapError, match="cannot read map file .*missing.txt"):
        load_map(tmp_path / "missing.txt")


def test_step_parts_pair_reading_and_odometry_and_drop_orphans():
    from collision_learner.ros.step_pairing import StepParts
    halves = StepParts()
    assert halves.add(5, reading="r5") == []
    assert halves.add(6, odometry="o6") == []
    assert halves.add(5, odometry="o5") == [(5, ("r5",), "o5")]
    assert halves.add(7, reading="r7") == [] and halves.add(7, odometry="o7") == [(7, ("r7",), "o7")]
    assert halves.add(7, reading="r7") == [] and halves.add(7, odometry="o7") == []     # duplicates
    assert halves.add(8, reading="r8") == []
    assert halves.incomplete == []                       # one sensor: a step lost no reading of several


def test_step_parts_match_every_sensor_by_step_and_refuse_a_step_missing_one():
    from collision_learner.ros.step_pairing import StepParts
    parts = StepParts(sensors=3)
    assert parts.add(4, reading="b4", sensor=1) == [] and parts.add(4, odometry="o4") == []
    assert parts.add(5, reading="c5", sensor=2) == [] and parts.add(4, reading="c4", sensor=2) == []
    assert parts.add(4, reading="a4", sensor=0) == [(4, ("a4", "b4", "c4"), "o4")]     # in the sensors' order
    assert parts.add(6, odometry="o6") == [] and parts.add(6, reading="a6") == [] and parts.add(6, "b6", sensor=1) == []
    assert parts.add(5, odometry="o5") == [] and parts.add(5, reading="a5") == []      # b5 never comes
    assert parts.add(6, reading="c6", sensor=2) == [(6, ("a6", "b6", "c6"), "o6")]
    assert parts.incomplete == [5]                       # refused, not glued to step 6's readings


def test_step_parts_start_over_with_a_restarted_simulator_clock():
    from collision_learner.ros.step_pairing import StepParts
    halves = StepParts()
    assert halves.add(9, reading="r9") == [] and halves.add(9, odometry="o9") == [(9, ("r9",), "o9")]
    assert halves.add(10, reading="old r10") == []                  # its odometry never came: the sim died
    assert halves.add(1, reading="r1") == [] and halves.add(1, odometry="o1") == [(1, ("r1",), "o1")]
    for step in range(2, 10):
        halves.add(step, reading=f"r{step}")
        halves.add(step, odometry=f"o{step}")
    assert halves.add(10, odometry="o10") == []          # never glued to the old clock's reading
    assert halves.add(10, reading="r10") == [(10, ("r10",), "o10")]


@pytest.mark.parametrize("max_range", [1, 2, 20])
def test_the_range_table_holds_every_cell_s_reading_as_the_sensor_reads_it(max_range):
    from uav_grid_sim.sensor import range_reading, range_table
    for seed in range(3):
        grid = generate_map(17, 11, 6, 1, 4, seed)
        table = range_table(grid, max_range)
        assert all(table[heading, y, x] == range_reading(grid, x, y, heading, max_range)
                   for heading in range(8) for y in range(grid.height) for x in range(grid.width))
