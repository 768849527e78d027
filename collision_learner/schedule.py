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


def start_run(world: World, window: ReadingWindow, speed: int, on_step=None) -> int:
    """Reset to the start and turn one full round so the window holds real readings; returns the moves made.

    ``on_step(k, result)`` sees the turn's steps, k = 1 .. 8."""
    world.reset()
    world.set_speed(speed)
    window.clear()
    for k in range(1, HEADING_COUNT + 1):
        result = world.step(Action.ROTATE_LEFT)
        window.push(result.reading)
        if on_step is not None:
            on_step(k, result)
    return HEADING_COUNT
