"""Where a stack's nodes go and what each is told: namespaces, a fleet's UAVs in ``uav<i>`` below the stack's,
their frames, their seeds counted on from the parameters file's, and the ROS arguments that say it. Used by
``stack``, the launch file and the benches alike. No ROS import."""

import yaml

from uav_collision_common.interface import uav_prefix

# Longer than the learner's uav_timeout (10 s): a fleet's learner holds a UAV's veto while its round waits
FLEET_VETO_TIMEOUT = 30.0


def namespace_arguments(namespace: str, clock: str = "clock") -> list:
    """ROS arguments that move a node into ``namespace``, with its simulated clock (``/clock`` -> ``clock``,
    relative to the namespace: a fleet's learner and watchers follow ``uav0/clock``)."""
    moved = ["-r", f"__ns:={namespace}"] if namespace else []
    return [*moved, "-r", f"/clock:={clock}"] if namespace or clock != "clock" else moved


def fleet_clock(uavs: int) -> str:
    """The clock a fleet's learner and watchers follow: uav0's simulated time."""
    return f"{uav_prefix(0, uavs)}clock"


def uav_namespace(namespace: str, index: int, uavs: int) -> str:
    """Where UAV ``index`` of the stack in ``namespace`` flies (``interface.uav_prefix``)."""
    return f"{namespace}/{uav_prefix(index, uavs)}".rstrip("/") if uavs > 1 else namespace


def uav_node(name: str, namespace: str, index: int, uavs: int, params_file: str, maps: str = "same") -> tuple:
    """(namespace, parameters, remappings) of UAV ``index``'s ``grid_sim`` or ``random_walk`` in a stack in
    ``namespace``: its frames prefixed, its map's and walk's seeds counted on from the file's, and in a fleet the
    learner above it obeyed, waited for longer than it waits for a UAV."""
    uav, parameters, remappings = uav_namespace(namespace, index, uavs), {}, {}
    if name == "grid_sim":
        if uav:
            parameters["frame_prefix"] = f"{uav.strip('/')}/"
        if maps == "each":
            parameters["seed"] = node_seed(params_file, "grid_sim") + index
    elif uavs > 1:
        learner = f"{namespace}/learner"
        parameters = {"seed": node_seed(params_file, "random_walk") + index, "learner_node": learner,
                      "veto_timeout": FLEET_VETO_TIMEOUT}
        remappings["learner/status"] = f"{learner}/status"
    return uav, parameters, remappings


def ros_arguments(parameters: dict, remappings: dict = None) -> list:
    return [*(argument for name, value in parameters.items() for argument in ("-p", f"{name}:={value}")),
            *(argument for name, value in (remappings or {}).items() for argument in ("-r", f"{name}:={value}"))]


def node_parameters(params_file: str, node: str) -> dict:
    """The parameters the file gives ``node`` (its section, ``/**/node`` or ``/ns/node``; none: {}); a file that is
    not YAML is a ValueError naming it."""
    try:
        with open(params_file) as file:
            sections = yaml.safe_load(file) or {}
    except yaml.YAMLError as error:
        raise ValueError(f"{params_file} is not a YAML parameters file: {str(error).splitlines()[0]}") from None
    for key, section in (sections.items() if isinstance(sections, dict) else ()):
        if isinstance(section, dict) and str(key).rsplit("/", 1)[-1] == node:
            return dict(section.get("ros__parameters") or {})
    return {}


def node_seed(params_file: str, node: str) -> int:
    """The ``seed`` the parameters file gives ``node`` (0 if none): a fleet's UAVs count on from it."""
    return int(node_parameters(params_file, node).get("seed", 0))
