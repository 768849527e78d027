"""Property-based tests (hypothesis) of the two parsers of outside input: the cmd_vel decoder and the map text."""

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from uav_grid_sim.grid import GridMap, MapError, parse_map
from uav_grid_sim.motion import SPEEDS, Action, Pose
from uav_grid_sim.wire import Command, CommandError, decode_twist, encode_twist

any_float = st.floats(allow_nan=True, allow_infinity=True)
cell_sizes = st.floats(min_value=0.001, max_value=1000.0)
commands = st.one_of(st.just(Command(Action.ROTATE_LEFT)), st.just(Command(Action.ROTATE_RIGHT)),
                     st.sampled_from(SPEEDS).map(lambda speed: Command(Action.FORWARD, speed)))


@given(commands, cell_sizes)
def test_every_action_survives_encoding_and_decoding(command, cell_size):
    assert decode_twist(*encode_twist(command, cell_size), cell_size) == command


@settings(max_examples=500)
@given(st.tuples(any_float, any_float, any_float), st.tuples(any_float, any_float, any_float), cell_sizes)
@example((8.98846567431158e+307, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5)     # move / cell_size overflowed to inf
def test_any_twist_is_one_action_or_a_command_error(linear, angular, cell_size):
    try:
        command = decode_twist(linear, angular, cell_size)
    except CommandError as error:
        assert "cmd_vel" in str(error)           # a message naming the field, never another exception
        return
    assert np.allclose(encode_twist(command, cell_size), (linear, angular), rtol=1e-6, atol=1e-6)


@given(st.text(alphabet="#.S \t\nx", max_size=80))
def test_any_map_text_parses_or_raises_a_map_error(text):
    try:
        grid = parse_map(text)
    except MapError as error:
        assert str(error).startswith("map text:")
        return
    assert grid.blocked.shape[0] >= 1 and not grid.blocked[grid.start.y, grid.start.x]


@st.composite
def grids(draw):
    height, width = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    blocked = np.array(draw(st.lists(st.booleans(), min_size=height * width, max_size=height * width)))
    blocked = blocked.reshape(height, width)
    x, y = draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1))
    blocked[y, x] = False
    return GridMap(blocked, Pose(x, y, 0))


@given(grids())
def test_a_map_survives_its_text_form(grid):
    parsed = parse_map(grid.to_text())
    assert np.array_equal(parsed.blocked, grid.blocked) and parsed.start == grid.start
