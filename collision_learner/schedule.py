"""The schedule of runs: how a run starts, which speed it flies at, which iteration a collision belongs to.

Kept apart from the loop (and torch) for the controller node and the Gymnasium environment."""

from collision_learner.events import ReadingWindow
from uav_grid_sim.motion import HEADING_COUNT, SPEEDS, Action
from uav_grid_sim.world import World


def speed_for_run(collisions_so_far: int) -> int:
    """The speed schedule: 1 for the first run, then the next speed after every collision."""
    return SPEEDS[collisions_so_far % len(SPEEDS)]


def iteration_of(collision_number: int) -> int:
    """One iteration is one collision learnt at each speed; collision numbers start at 1."""
    return (collision_number - 1) // len(SPEEDS) + 1


def start_run(world: World, window: ReadingWindow, speed: int) -> int:
    """Reset to the start and turn one full round so the window holds real readings; returns the moves made."""
    world.reset()
    world.set_speed(speed)
    window.clear()
    for _ in range(HEADING_COUNT):
        window.push(world.step(Action.ROTATE_LEFT).reading)
    return HEADING_COUNT
