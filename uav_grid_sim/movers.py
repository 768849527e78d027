"""Moving obstacles ("movers"): each fills one cell and moves once per world step, by its kind.

- ``random``: to a free neighbouring cell (of 8) or staying, uniformly at random, as MiniGrid's Dynamic-Obstacles;
- ``patrol``: back and forth along a straight segment, ``length`` cells from its start along ``heading``;
- ``bounce``: straight on along ``heading`` until blocked, then back.

A cell is free for a mover when it is inside the grid, not an obstacle, not another mover and not the UAV's: a
mover never moves into the UAV. Movers move one after another in their order, each seeing where the ones before
it went. ``options`` gives every move a mover can make with its probability, so the world draws a move from it
and ``collision_probability`` enumerates them exactly.
"""

from dataclasses import dataclass

from uav_grid_sim.motion import HEADING_VECTORS

KINDS = ("random", "patrol", "bounce")
STAY = (0, 0)


@dataclass(frozen=True)
class MoverSpec:
    """Where a mover starts, as the map holds it."""
    kind: str
    x: int
    y: int
    heading: int = 0        # patrol and bounce: the direction it sets off in
    length: int = 0         # patrol: the cells of its segment past the start

    def path(self) -> list:
        """A patrol's segment, its start first; the start alone for the other kinds."""
        dx, dy = HEADING_VECTORS[self.heading]
        return [(self.x + k * dx, self.y + k * dy) for k in range(self.length + 1 if self.kind == "patrol" else 1)]


@dataclass(frozen=True)
class MoverState:
    """Where a mover is, and for patrol and bounce which way it goes (+1 along its heading, -1 back)."""
    x: int
    y: int
    sense: int = 1

    @property
    def cell(self) -> tuple:
        return self.x, self.y


def start_state(spec: MoverSpec) -> MoverState:
    return MoverState(spec.x, spec.y)


def options(spec: MoverSpec, state: MoverState, taken) -> list:
    """[(next state, probability)] of one mover's move; ``taken(x, y)`` says whether a cell is not free for it."""
    if spec.kind == "random":
        steps = [STAY] + [vector for vector in HEADING_VECTORS if not taken(state.x + vector[0], state.y + vector[1])]
        return [(MoverState(state.x + dx, state.y + dy), 1.0 / len(steps)) for dx, dy in steps]
    dx, dy = HEADING_VECTORS[spec.heading]
    if spec.kind == "patrol":
        return [(_patrol_step(spec, state, dx, dy, taken), 1.0)]
    sense = state.sense
    if taken(state.x + sense * dx, state.y + sense * dy):
        sense = -sense
    ahead = (state.x + sense * dx, state.y + sense * dy)
    return [(MoverState(*ahead, sense) if not taken(*ahead) else MoverState(state.x, state.y, sense), 1.0)]


def _patrol_step(spec: MoverSpec, state: MoverState, dx: int, dy: int, taken) -> MoverState:
    """The next cell of the segment, turning at its ends; waiting where the next cell is taken."""
    along = max(abs(state.x - spec.x), abs(state.y - spec.y))      # cells from the segment's start
    sense = state.sense
    if not 0 <= along + sense <= spec.length:
        sense = -sense
    ahead = (state.x + sense * dx, state.y + sense * dy)
    return MoverState(*ahead, sense) if not taken(*ahead) else MoverState(state.x, state.y, sense)


def move_all(specs, states: list, blocked, uav: tuple, draw) -> list:
    """Every mover's move in order; ``draw(count)`` picks one of ``count`` equally likely options (the world's
    random stream); ``blocked(x, y)``: the static map."""
    states = list(states)
    for index, spec in enumerate(specs):
        moves = options(spec, states[index], _taken_for(index, states, blocked, uav))
        states[index] = moves[draw(len(moves)) if len(moves) > 1 else 0][0]
    return states


def _taken_for(index: int, states: list, blocked, uav: tuple):
    others = {state.cell for other, state in enumerate(states) if other != index}
    others.add(uav)
    return lambda x, y: blocked(x, y) or (x, y) in others


def collision_probability(specs, states: list, blocked, uav: tuple, path: list) -> float:
    """The probability that a cell of ``path`` holds a mover once every mover has moved; exact, from every
    option of the movers that can reach the path or sway one that can (the others cannot change the outcome)."""
    if any(blocked(x, y) for x, y in path):
        return 1.0
    relevant = _relevant(states, path)
    if not relevant:
        return 0.0
    fixed = [state for index, state in enumerate(states) if index not in relevant]
    outcomes = {tuple(states[index] for index in relevant): 1.0}
    for position, index in enumerate(relevant):
        following = {}
        for joint, chance in outcomes.items():
            others = [*fixed, *joint]
            taken = _taken_for(len(fixed) + position, others, blocked, uav)
            for state, option_chance in options(specs[index], joint[position], taken):
                key = (*joint[:position], state, *joint[position + 1:])
                following[key] = following.get(key, 0.0) + chance * option_chance
        outcomes = following
    cells = set(path)
    return sum(chance for joint, chance in outcomes.items() if any(state.cell in cells for state in joint))


def _relevant(states: list, path: list) -> list:
    """Indices, in order, of the movers one step from the path, and of every mover two cells from one of them
    (the cell it takes can change where that one may go), and so on."""
    def near(a: tuple, b: tuple, cells: int) -> bool:
        return max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= cells

    chosen = {index for index, state in enumerate(states) if any(near(state.cell, cell, 1) for cell in path)}
    grown = True
    while grown:
        grown = False
        for index, state in enumerate(states):
            if index not in chosen and any(near(state.cell, states[other].cell, 2) for other in chosen):
                chosen.add(index)
                grown = True
    return sorted(chosen)
