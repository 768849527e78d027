"""highway-env's ``highway-v0`` family as the shield sees it: the ego vehicle's own range sensors, read from the
road (not from the agent's observation, which stays highway-env's), and the meta-actions that can crash judged.

The sensors are the free gaps, bumper to bumper, to the nearest vehicle ahead in the ego's lane and in each lane
beside it, and behind in each lane beside it (what a lane change cuts into), in cells of ``CELL`` metres up to
``RANGE`` cells; a lane that does not exist reads as free, since a lane change into it leaves the ego where it is.
Two steps of them make an event, so the model sees each gap close. highway-env needs the highway extra:
``pip install -e '.[highway]'``."""

import gymnasium

from collision_learner.shield.protocol import ShieldProtocol

# highway-env's DiscreteMetaAction: 0 LANE_LEFT, 1 IDLE, 2 LANE_RIGHT, 3 FASTER, 4 SLOWER; every one but slowing
# down can drive the ego into a vehicle, so slowing down is what replaces a vetoed one.
LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER = range(5)
CELL = 5.0          # metres per cell: one car length
RANGE = 20          # cells: 100 m, four seconds at highway-fast-v0's top speed
# REP 103: positive angles are to the left
SENSORS = f"0:{RANGE},45:{RANGE},-45:{RANGE},135:{RANGE},-135:{RANGE}"
WINDOW = 2
# steps (seconds in highway-fast-v0) from the move that closes a gap too far to the crash it makes: braking from
# 30 to 20 m/s takes seconds, so the move to fear is the one that left too little room, not the last one (a DQN
# agent's training crashes behind the shield in 4,000 steps, seed 0: 40 at 5 steps, 27 at 8; docs/shield.md)
HORIZON = 8


def highway_protocol(env: gymnasium.Env) -> ShieldProtocol:
    """The protocol of a highway-env environment with discrete meta-actions (``highway-fast-v0``): it reads the gaps
    from ``env.unwrapped``'s road each step; a collision is ``info["crashed"]``."""
    road_env = env.unwrapped
    if not (hasattr(road_env, "road") and hasattr(road_env, "vehicle")):
        raise ValueError(f"highway_protocol: {type(road_env).__name__} is not a highway-env environment (it has no "
                         f"road and ego vehicle)")
    return ShieldProtocol(forward_action=IDLE, judged_actions=(IDLE, FASTER, LANE_LEFT, LANE_RIGHT), horizon=HORIZON,
                          safe_actions=(SLOWER,), window_length=WINDOW, sensors=SENSORS, collision_key="crashed",
                          readings=lambda observation, info: gaps(road_env), cell=CELL)


def gaps(road_env) -> tuple:
    """The five gaps in metres, in the order of ``SENSORS``, each in (0, RANGE * CELL]."""
    ego, road = road_env.vehicle, road_env.road
    top = RANGE * CELL
    lane = ego.lane_index[2]
    lanes = len(road.network.all_side_lanes(ego.lane_index))
    ahead = {offset: top for offset in (0, -1, 1)}
    behind = {-1: top, 1: top}
    heading_to = ego.target_lane_index[2]        # in a lane change, the lane it moves into is its own too
    for other in road.vehicles:
        offset = other.lane_index[2] - lane
        if other is ego or abs(offset) > 1:
            continue
        along = other.position[0] - ego.position[0]
        gap = abs(along) - (ego.LENGTH + other.LENGTH) / 2
        if other.lane_index[2] == heading_to != lane and along >= 0:
            ahead[0] = min(ahead[0], gap)
        if along >= 0 or (offset and gap <= 0):         # a vehicle alongside blocks a lane change either way
            ahead[offset] = min(ahead[offset], gap)
        if offset and along <= 0:
            behind[offset] = min(behind[offset], gap)
    for offset in (-1, 1):
        if not 0 <= lane + offset < lanes:
            ahead[offset] = behind[offset] = top
    # lane ids grow to the right: -1 is the lane on the left
    return tuple(min(max(gap, 0.01), top) for gap in (ahead[0], ahead[-1], ahead[1], behind[-1], behind[1]))
