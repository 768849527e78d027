"""Where ROS begins: the core imports no ROS, and the world never imports the learning."""

import ast
import importlib.util
import subprocess
import sys
import textwrap
from pathlib import Path
from xml.etree import ElementTree

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROS_MODULES = ("rclpy", "rosbags", "ament_index_python", "rcl_interfaces", "std_msgs", "std_srvs", "sensor_msgs",
               "nav_msgs", "geometry_msgs", "builtin_interfaces", "rosgraph_msgs", "tf2_msgs", "uav_collision_msgs",
               "launch", "launch_ros")


def modules(package: str, include_ros: bool) -> list:
    names = []
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if "ros" in parts and not include_ros:
            continue
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def import_with_blocked(module_names: list, blocked: tuple, allowed: tuple = ()) -> subprocess.CompletedProcess:
    """Imports the modules in a fresh interpreter where importing any of the packages ``blocked`` fails, but for
    the modules ``allowed``."""
    script = textwrap.dedent(f"""
        import importlib, importlib.abc, sys
        BLOCKED = {blocked!r}
        ALLOWED = {allowed!r}
        class Blocker(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path, target=None):
                if name.split(".")[0] in BLOCKED and name not in ALLOWED:
                    raise ImportError(f"{{name}} is blocked here")
        sys.meta_path.insert(0, Blocker())
        for name in {module_names!r}:
            importlib.import_module(name)
    """)
    return subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_every_core_module_imports_with_ros_unimportable():
    core = modules("uav_grid_sim", include_ros=False) + modules("collision_learner", include_ros=False)
    assert "collision_learner.core.learner" in core and "uav_grid_sim.world" in core
    run = import_with_blocked(core, ROS_MODULES)
    assert run.returncode == 0, run.stderr


def test_the_world_and_its_ros_adapter_never_import_the_learning():
    pytest.importorskip("rclpy")
    run = import_with_blocked(modules("uav_grid_sim", include_ros=True), ("collision_learner",))
    assert run.returncode == 0, run.stderr


def test_the_entry_points_catch_ctrl_c_before_anything_heavy_loads():
    """A node the stack stops while it still imports must see the signal caught, not a KeyboardInterrupt
    raised inside numpy's import: the entry modules and their packages import nothing heavy."""
    run = import_with_blocked(["uav_grid_sim.ros.entry", "collision_learner.ros.entry",
                               "collision_learner.experiment.entry"],
                              ("numpy", "torch", *ROS_MODULES))
    assert run.returncode == 0, run.stderr


def test_the_blocker_fails_a_module_that_crosses_the_wall():
    run = import_with_blocked(["collision_learner.ros.stack"], ROS_MODULES)
    assert run.returncode != 0 and "rclpy is blocked here" in run.stderr


# What each room of the learning package may import of the others: the layers its import graph already had.
ROOMS = {"core": set(), "view": set(), "evaluation": {"core"}, "shield": {"core", "evaluation"},
         "experiment": {"core", "evaluation", "view"}, "ros": {"core", "evaluation", "view"}}


def wall_crossings(package: Path) -> list:
    """Every import in ``package`` (a folder of rooms) of a room its own may not import: [(file, room), ...]."""
    crossings = []
    for path in sorted(package.rglob("*.py")):
        room = path.relative_to(package).parts[0]
        for node in ast.walk(ast.parse(path.read_text())):
            names = [alias.name for alias in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.module:      # from collision_learner import core: the alias
                names = [f"{node.module}.{alias.name}" for alias in node.names] if node.module == package.name \
                    else [node.module]
            for name in names:
                parts = name.split(".")
                if parts[0] == package.name and len(parts) > 1 and parts[1] in ROOMS and \
                        parts[1] != room and parts[1] not in ROOMS.get(room, ()):
                    crossings.append((str(path.relative_to(package.parent)), parts[1]))
    return crossings


def test_the_learning_package_is_its_rooms_each_saying_in_a_line_what_it_owns():
    package = ROOT / "collision_learner"
    assert {path.name for path in package.iterdir() if path.suffix == ".py"} == {"__init__.py"}
    assert {path.name for path in package.iterdir() if path.is_dir() and path.name != "__pycache__"} == set(ROOMS)
    for room in ROOMS:
        docstring = ast.get_docstring(ast.parse((package / room / "__init__.py").read_text()))
        assert docstring and "\n" not in docstring, f"collision_learner/{room}/__init__.py: a one-line docstring"


def test_each_room_imports_only_the_rooms_beneath_it():
    assert wall_crossings(ROOT / "collision_learner") == []


def test_the_wall_check_finds_a_room_that_crosses_its_wall(tmp_path):
    (tmp_path / "collision_learner" / "core").mkdir(parents=True)
    (tmp_path / "collision_learner" / "core" / "events.py").write_text(
        "from collision_learner.shield import LearnedShield\nfrom collision_learner.core import model\n")
    (tmp_path / "collision_learner" / "view").mkdir()
    (tmp_path / "collision_learner" / "view" / "sink.py").write_text("import collision_learner.evaluation.truth\n")
    assert wall_crossings(tmp_path / "collision_learner") == [("collision_learner/core/events.py", "shield"),
                                                               ("collision_learner/view/sink.py", "evaluation")]


def test_the_node_graph_in_the_docs_is_drawn_from_the_interface_table():
    spec = importlib.util.spec_from_file_location("node_graph", ROOT / "scripts" / "node_graph.py")
    node_graph = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(node_graph)
    assert (ROOT / "docs" / "node_graph.svg").read_text() == node_graph.svg(), \
        "docs/node_graph.svg is stale: run .venv/bin/python scripts/node_graph.py"


def imported_top_level(folders: tuple) -> set:
    names = set()
    for folder in folders:
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    names.update(alias.name.split(".")[0] for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.level == 0:
                    names.add(node.module.split(".")[0])
    return names


def test_every_ros_package_the_code_imports_is_declared_in_package_xml():
    packages = pytest.importorskip("ament_index_python.packages")
    ros_packages = set(packages.get_packages_with_prefixes())
    manifest = ElementTree.parse(ROOT / "package.xml").getroot()
    declared = {element.text for tag in ("depend", "exec_depend", "build_depend") for element in manifest.iter(tag)}
    tests = {element.text for element in manifest.iter("test_depend")} | declared
    imported = imported_top_level(("uav_grid_sim", "collision_learner", "launch")) & ros_packages
    assert "rclpy" in imported and imported <= declared, f"not declared: {sorted(imported - declared)}"
    imported_by_tests = imported_top_level(("test",)) & ros_packages
    assert imported_by_tests <= tests, f"not declared for the tests: {sorted(imported_by_tests - tests)}"


COMMON = ROOT / "colcon_ws" / "src" / "uav_collision_common"
SOURCE_FOLDERS = (ROOT / "uav_grid_sim", ROOT / "collision_learner", COMMON / "uav_collision_common", ROOT / "bench",
                  ROOT / "scripts", ROOT / "launch")


def test_the_shared_plumbing_imports_neither_the_world_nor_the_learning_but_the_settings():
    """``Setting`` lives in the ROS-free world, where the cores (and a ``pip install`` without ROS) import it; the
    ROS plumbing makes parameters from it and takes nothing else of the project."""
    pytest.importorskip("rclpy")
    shared = [f"uav_collision_common.{path.stem}" for path in sorted((COMMON / "uav_collision_common").glob("*.py"))]
    assert "uav_collision_common.endpoints" in shared
    run = import_with_blocked(shared, ("uav_grid_sim", "collision_learner"), ("uav_grid_sim", "uav_grid_sim.settings"))
    assert run.returncode == 0, run.stderr
    crossing = import_with_blocked(["uav_collision_common.parameters"], ("uav_grid_sim",), ("uav_grid_sim",))
    assert "uav_grid_sim.settings is blocked here" in crossing.stderr


def test_the_worlds_ros_room_holds_the_simulator_and_takes_from_the_shared_plumbing_what_a_simulator_needs():
    assert {path.stem for path in (ROOT / "uav_grid_sim" / "ros").glob("*.py")} == {"__init__", "entry", "sim_node"}
    taken = set()
    for path in (ROOT / "uav_grid_sim").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("uav_collision_common."):
                taken.update(f"{node.module.split('.')[1]}.{alias.name}" for alias in node.names)
    assert taken <= {"diagnostics.OK", "diagnostics.report_diagnostics", "duplicates.claim_name",
                     "endpoints.available", "endpoints.publisher", "endpoints.service", "endpoints.steady_timer",
                     "endpoints.subscription", "matching.MatchedOutbox", "node_runner.run_node", "parameters.declare",
                     "parameters.declare_config", "parameters.on_change", "stop_signals.run"}, taken


def project_settings() -> dict:
    """Every Setting a module of the three packages defines: {description: [where], ...}."""
    import pkgutil

    from uav_grid_sim.settings import Setting
    found = {}
    for package in ("uav_collision_common", "uav_grid_sim", "collision_learner"):
        root = importlib.import_module(package)
        for info in pkgutil.walk_packages(root.__path__, package + "."):
            module = importlib.import_module(info.name)
            for name, value in vars(module).items():
                if isinstance(value, Setting) and getattr(module, "__name__", "") == info.name:
                    found.setdefault(id(value), (value, f"{info.name}.{name}"))
    return {setting: where for setting, where in found.values()}


def calls(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            yield node, getattr(node.func, "id", getattr(node.func, "attr", ""))


def test_every_setting_is_written_once_and_every_parameter_and_option_is_made_from_one():
    """A setting's description and range live in its Setting alone: no second Setting says the same, no
    parameter is declared but from a Setting, and no option added with a copy of its text or of its option."""
    pytest.importorskip("rclpy")
    settings = project_settings()
    assert len(settings) > 40, "the settings were not found"
    descriptions = [setting.description for setting in settings]
    assert len(set(descriptions)) == len(descriptions), \
        sorted(where for setting, where in settings.items() if descriptions.count(setting.description) > 1)
    # experiment's --seed is the base seed of its trials, not the learner's: an option of its own
    options = {setting.option for setting in settings} - {"--seed"}
    texts = []
    for path in (path for folder in SOURCE_FOLDERS for path in folder.rglob("*.py")):
        texts += [node.value for node in ast.walk(ast.parse(path.read_text()))
                  if isinstance(node, ast.Constant) and isinstance(node.value, str)]
        for call, name in calls(path):
            keywords = {keyword.arg for keyword in call.keywords}
            where = f"{path.relative_to(ROOT)}:{call.lineno}"
            assert name != "declare" or (len(call.args) == 2 and not keywords), f"declare without a Setting at {where}"
            assert name != "declare_parameter" or path.name == "parameters.py", f"a parameter declared at {where}"
            if name == "add_argument" and path.is_relative_to(ROOT / "collision_learner"):     # the benches' own
                literal = {arg.value for arg in call.args if isinstance(arg, ast.Constant)}
                assert not literal & options, f"a setting's option {literal & options} added by hand at {where}"
    copied = [text for text in set(descriptions) if texts.count(text) > 1]
    assert not copied, f"a setting's description written again: {copied}"
