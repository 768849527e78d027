"""One clock for the whole stack: grid_sim's steps. Step k is k * 0.1 s of simulated time, and every reading
carries its step as its stamp, so a node on wall time would stamp what it says on another clock than what it
heard. Every node runs with ``use_sim_time`` true, given or not; false, at start or later, is refused."""

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

USE_SIM_TIME = "use_sim_time"
WHY = ("expected true: the stack has one clock, grid_sim's simulated steps (each reading is stamped with its "
       "step), and wall time beside it would mix clocks")


def refused(value) -> str:
    return f"{USE_SIM_TIME}:={str(value).lower()}: {WHY}"


def keep_simulated_time(node) -> None:
    """Sets ``use_sim_time`` true on ``node`` and refuses any change of it; a ValueError if its command line or
    parameters file asked for anything else (rclpy keeps what they asked for only in ``_parameter_overrides``)."""
    asked = node._parameter_overrides.get(USE_SIM_TIME)
    if asked is not None and asked.value is not True:
        raise ValueError(refused(asked.value))
    node.set_parameters([Parameter(USE_SIM_TIME, value=True)])

    def refuse_wall_time(parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == USE_SIM_TIME and parameter.value is not True:
                return SetParametersResult(successful=False, reason=refused(parameter.value))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(refuse_wall_time)
