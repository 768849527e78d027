"""ROS parameters made from settings (``settings.Setting``): declared with a descriptor that says what the
setting says (description, range, read-only unless a change takes effect), and changed at run time the way
rclpy means it: checked in the on-set callback, applied in the post-set one, so a change that any check
refuses is never half-applied."""

import array

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult

from uav_grid_sim.settings import Setting, settings_of


def descriptor(setting: Setting) -> ParameterDescriptor:
    described = ParameterDescriptor(description=setting.description, read_only=not setting.runtime,
                                    additional_constraints=setting.expected(),
                                    dynamic_typing=setting.integers_as_text)
    if setting.kind in (int, float) and not isinstance(setting.default, bool):
        if setting.low is None or setting.high is None:
            raise TypeError(f"the number parameter {setting.name} needs both bounds for its descriptor")
        if setting.kind is float:
            described.floating_point_range = [FloatingPointRange(from_value=float(setting.low),
                                                                 to_value=float(setting.high), step=0.0)]
        else:
            described.integer_range = [IntegerRange(from_value=setting.low, to_value=setting.high, step=1)]
    return described


def declare(node, setting: Setting):
    """Declares ``setting`` on ``node`` and returns its value, checked (a ValueError names a bad one)."""
    value = node.declare_parameter(setting.name, setting.default, descriptor(setting)).value
    return setting.check(setting.from_integers(list(value) if isinstance(value, array.array) else value))


def declare_config(node, config_class, **others):
    """A dataclass built from one parameter per setting of its fields (``settings.settings_of``)."""
    return config_class(**{setting.name: declare(node, setting) for setting in settings_of(config_class)}, **others)


def on_change(node, changes: dict, check=None) -> None:
    """Run-time changes of ``node``'s parameters: ``changes`` maps each runtime setting to the function that
    applies a new value. ``check(name, value)`` may refuse a change the setting alone allows (a ValueError)."""
    by_name = {setting.name: (setting, apply) for setting, apply in changes.items()}

    def validate(parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name in by_name:
                try:
                    by_name[parameter.name][0].check(parameter.value)
                    if check is not None:
                        check(parameter.name, parameter.value)
                except ValueError as error:
                    return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def apply(parameters) -> None:
        for parameter in parameters:
            if parameter.name in by_name:
                by_name[parameter.name][1](parameter.value)

    node.add_on_set_parameters_callback(validate)
    node.add_post_set_parameters_callback(apply)
