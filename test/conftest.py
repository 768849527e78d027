import textwrap

import pytest

from uav_grid_sim.grid import parse_map


@pytest.fixture
def box_map():
    """A 7 x 5 room whose only obstacles are the border; the UAV starts at (1, 1) facing east."""
    return parse_map(textwrap.dedent("""\
        .......
        .......
        .......
        .S.....
        .......
    """))
