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
from typing import NamedTuple

from uav_grid_sim.motion import HEADING_VECTORS

KINDS = ("random", "patrol", "bounce")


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


class MoverState(NamedTuple):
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
    moves = _moves(spec, state, taken)
    return [(MoverState(*move), 1.0 / len(moves)) for move in moves]


def _moves(spec: MoverSpec, state: MoverState, taken) -> list:
    """The equally likely next states of one mover, as (x, y, sense) tuples (a MoverState made only for the one
    taken: making them all would cost more than the move)."""
    x, y, sense = state
    if spec.kind == "random":
        return [state] + [(x + dx, y + dy, 1) for dx, dy in HEADING_VECTORS if not taken(x + dx, y + dy)]
    dx, dy = HEADING_VECTORS[spec.heading]
    if spec.kind == "patrol":
        if not 0 <= max(abs(x - spec.x), abs(y - spec.y)) + sense <= spec.length:     # cells from the start
            sense = -sense
    elif taken(x + sense * dx, y + sense * dy):        # bounce
        sense = -sense
    ahead_x, ahead_y = x + sense * dx, y + sense * dy
    return [(x, y, sense) if taken(ahead_x, ahead_y) else (ahead_x, ahead_y, sense)]


def move_all(specs, states: list, free: frozenset, uav: tuple, draw) -> list:
    """Every mover's move in order; ``draw(count)`` picks one of ``count`` equally likely options (the world's
    random stream); ``free``: the cells of the grid that are not obstacles."""
    states = list(states)
    occupied = {state.cell for state in states}
    occupied.add(uav)

    def taken(x: int, y: int) -> bool:
        return (x, y) not in free or (x, y) in occupied

    for index, spec in enumerate(specs):
        state = states[index]
        occupied.discard((state[0], state[1]))
        moves = _moves(spec, state, taken)
        state = MoverState(*moves[draw(len(moves)) if len(moves) > 1 else 0])
        states[index] = state
        occupied.add((state[0], state[1]))
    return states


def collision_probability(specs, states: list, free: frozenset, uav: tuple, path: list) -> float:
    """The probability that a cell of ``path`` holds a mover once every mover has moved; exact, from every
    option of the movers that can reach the path or sway one that can (the others cannot change the outcome)."""
    if any(cell not in free for cell in path):
        return 1.0
    relevant = _relevant(states, path)
    if not relevant:
        return 0.0
    waiting = [states[index].cell for index in relevant]          # where each relevant mover is before it moves
    occupied = {state.cell for index, state in enumerate(states) if index not in relevant}
    occupied.add(uav)
    cells = set(path)
    # (whether a mover has landed on the path, the cells movers moved to that a later one can bump into) -> chance:
    # a later mover sees only its 8 neighbours, so other moved cells are forgotten and their joint options merge
    outcomes = {(False, ()): 1.0}
    for position, index in enumerate(relevant):
        later = waiting[position + 1:]
        following = {}
        for (hit, moved), chance in outcomes.items():
            around = occupied.union(later, moved)
            for state, option_chance in options(specs[index], states[index],
                                                lambda x, y: (x, y) not in free or (x, y) in around):
                kept = tuple(cell for cell in (*moved, state.cell) if any(_near(cell, other, 1) for other in later))
                key = (hit or state.cell in cells, kept)
                following[key] = following.get(key, 0.0) + chance * option_chance
        outcomes = following
    return sum(chance for (hit, _), chance in outcomes.items() if hit)


def _near(a: tuple, b: tuple, cells: int) -> bool:
    return max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= cells


def _relevant(states: list, path: list) -> list:
    """Indices, in order, of the movers one step from the path, and of every mover two cells from one of them
    (the cell it takes can change where that one may go), and so on."""
    chosen = {index for index, state in enumerate(states) if any(_near(state.cell, cell, 1) for cell in path)}
    grown = True
    while grown:
        grown = False
        for index, state in enumerate(states):
            if index not in chosen and any(_near(state.cell, states[other].cell, 2) for other in chosen):
                chosen.add(index)
                grown = True
    return sorted(chosen)
