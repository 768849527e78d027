"""The launch file's arguments, checked as strictly as the nodes check them, without launching anything."""

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def launch_file():
    pytest.importorskip("launch_ros")
    spec = importlib.util.spec_from_file_location("learning_launch", ROOT / "launch" / "learning.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def given(launch_file, **arguments) -> SimpleNamespace:
    defaults = {name: default for name, (default, _) in launch_file.arguments().items()}
    return SimpleNamespace(launch_configurations={**defaults, **arguments})


@pytest.mark.parametrize("arguments, message", [
    ({"uavs": "²"}, "uavs:='²': expected an integer from 1 to 64, got '²'"),
    ({"uavs": "two"}, "uavs:='two': expected an integer from 1 to 64, got 'two'"),
    ({"uavs": "65"}, "uavs:='65': expected an integer from 1 to 64, got '65'"),
    ({"iterations": "2000000"}, "iterations:='2000000': expected an integer from 0 to 1000000, got '2000000'"),
    ({"iterations": "-1"}, "iterations:='-1': expected an integer from 0 to 1000000, got '-1'"),
])
def test_a_launch_argument_a_node_would_refuse_is_refused_by_the_launch_in_one_line(launch_file, arguments, message):
    with pytest.raises(ValueError) as refused:
        launch_file.checked(given(launch_file, **arguments))
    assert str(refused.value) == message


def test_the_defaults_pass(launch_file):
    assert launch_file.checked(given(launch_file))["uavs"] == "1"
