"""One source per setting: its name, default, description and range, written once. A ROS parameter
(``parameters.declare``) and a command-line option (``add_options``) are both made from it, and a value is
checked against it wherever it comes from (a dataclass, a parameter change, the command line).

Plain Python, no ROS import: the world's and the learning's cores define their settings with it.
"""

import argparse
import dataclasses
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Setting:
    name: str                   # the ROS parameter and the dataclass field
    default: object             # its type (bool, int, float, str) is the setting's type
    description: str
    low: object = None          # inclusive bounds, unless above_low / below_high make them strict
    high: object = None
    above_low: bool = False
    below_high: bool = False
    choices: tuple = ()
    runtime: bool = False       # a change while the node runs takes effect; otherwise the parameter is read-only
    flag: str = ""              # the command-line option, where it is not --name-with-dashes
    integers_as_text: bool = False   # a text setting that may also be given as integers: 45 or [-45, 0, 45]

    def from_integers(self, value):
        """``value`` as this setting takes it: integers (one, or a list) as their text, comma-separated."""
        if self.integers_as_text and isinstance(value, int) and not isinstance(value, bool):
            return str(value)
        if self.integers_as_text and isinstance(value, (list, tuple)) and value and \
                all(isinstance(item, int) and not isinstance(item, bool) for item in value):
            return ",".join(str(item) for item in value)
        return value

    @property
    def option(self) -> str:
        return self.flag or "--" + self.name.replace("_", "-")

    @property
    def kind(self) -> type:
        return type(self.default)

    def expected(self) -> str:
        """What a value must be, in words: 'an integer from 1 to 20', 'a number above 0 and below 1'."""
        if self.choices:
            return "one of " + ", ".join(repr(choice) for choice in self.choices)
        noun = {bool: "true or false", int: "an integer", float: "a number", str: "a text"}[self.kind]
        if self.low is None and self.high is None:
            return noun
        low, high = _number(self.low), _number(self.high)
        lower = None if self.low is None else f"above {low}" if self.above_low else f"at least {low}"
        upper = None if self.high is None else f"below {high}" if self.below_high else f"at most {high}"
        if lower and upper and not (self.above_low or self.below_high):
            return f"{noun} from {low} to {high}"
        return f"{noun} " + " and ".join(bound for bound in (lower, upper) if bound)

    def check(self, value):
        """``value`` if it fits the setting, else a ValueError naming it and what was expected."""
        if not self.fits(value):
            raise ValueError(f"{self.name} must be {self.expected()}, got {value!r}")
        return value

    def fits(self, value) -> bool:
        if self.kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                return False
        elif self.kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return False
        elif not isinstance(value, self.kind):
            return False
        if self.choices:
            return value in self.choices
        if self.low is not None and (value <= self.low if self.above_low else value < self.low):
            return False
        return self.high is None or not (value >= self.high if self.below_high else value > self.high)

    def parse(self, text: str):
        """A command-line value: ``text`` as the setting's type, checked (argparse shows the error in one line)."""
        try:
            value = self.kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {self.expected()}, got {text!r}") from None
        if not self.fits(value):
            raise argparse.ArgumentTypeError(f"expected {self.expected()}, got {text!r}")
        return value

    def field(self):
        """A dataclass field with this setting's default, found again by ``settings_of``."""
        return dataclasses.field(default=self.default, metadata={"setting": self})


def _number(value) -> str:
    return format(value, "g") if isinstance(value, float) else str(value)


def settings_of(config_class) -> tuple:
    """The settings of a dataclass whose fields were made by ``Setting.field``, in field order."""
    found = []
    for field in dataclasses.fields(config_class):
        setting = field.metadata.get("setting")
        if setting is not None:
            if setting.name != field.name:
                raise TypeError(f"{config_class.__name__}.{field.name} is made from the setting {setting.name!r}")
            found.append(setting)
    return tuple(found)


def check_settings(config) -> None:
    """Every setting field of the dataclass instance ``config`` checked against its setting."""
    for setting in settings_of(type(config)):
        setting.check(getattr(config, setting.name))


def add_options(group, settings) -> None:
    """One command-line option per setting, its value in ``namespace.<name>``."""
    for setting in settings:
        if setting.kind is bool:
            group.add_argument(setting.option, dest=setting.name, default=setting.default, help=setting.description,
                               action=argparse.BooleanOptionalAction)
        elif setting.choices:
            group.add_argument(setting.option, dest=setting.name, default=setting.default, help=setting.description,
                               choices=setting.choices)
        else:
            group.add_argument(setting.option, dest=setting.name, default=setting.default, help=setting.description,
                               type=setting.parse, metavar=setting.name.upper())


def config_from_options(config_class, namespace, **others):
    """``config_class`` built from the options ``add_options`` made for its settings (and ``others``)."""
    return config_class(**{setting.name: getattr(namespace, setting.name) for setting in settings_of(config_class)},
                        **others)


def config_from_parameters(config_class, parameters: dict):
    """``config_class`` from the values a ROS parameters file gives a node (those of its fields there; the rest at
    their defaults); a bad value is a ValueError naming it."""
    names = {field.name for field in dataclasses.fields(config_class)}
    return config_class(**{name: value for name, value in parameters.items() if name in names})
