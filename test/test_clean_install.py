"""`pip install .` in a clean venv (no ROS, no scripts/setup.sh) gives a working shield, Gymnasium environments and
core: the README's shield example runs there, outside the clone."""

import re
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# The CPU build that requirements.txt pins: an open range would pull the CUDA one, gigabytes of it.
TORCH = "torch==2.13.0"


def readme_shield_example(steps: int) -> str:
    """The README's Python example, trained for ``steps`` steps instead of its 20,000."""
    code = re.search(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1)
    code = "\n".join(line[2:] if line.startswith("  ") else line for line in code.splitlines())
    assert "total_timesteps=20_000" in code, "the README's example changed: update this test"
    return code.replace("total_timesteps=20_000", f"total_timesteps={steps}")


def source_copy(folder: Path) -> Path:
    """The clone's files (not what git ignores: no venv, no build folder) in ``folder``: pip builds in the source
    tree, and would leave its build there, or build from a stale one."""
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                            text=True, check=True).stdout.splitlines()
    for name in listed:
        if (ROOT / name).is_file():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, folder / name)
    return folder


def run(python: Path, *arguments, cwd: Path, timeout: int = 900) -> subprocess.CompletedProcess:
    done = subprocess.run([python, *arguments], cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    return done


@pytest.mark.slow
def test_pip_install_in_a_clean_venv_runs_the_readme_shield_example(tmp_path):
    """Alone, the package brings what its core, shield, environments and experiment import; with the peers extra,
    the README's example (PPO behind the shield) runs as written."""
    clean = tmp_path / "venv"
    venv.create(clean, with_pip=True)
    python = clean / "bin" / "python"
    source = source_copy(tmp_path / "source")
    run(python, "-m", "pip", "install", "--quiet", TORCH, str(source), cwd=tmp_path)
    imported = run(python, "-c", "import collision_learner.core.learner, collision_learner.shield, uav_grid_sim.gym, "
                   "collision_learner.experiment.command, sys; "
                   "print(sorted(m for m in sys.modules if m.startswith(('rclpy', 'rosidl'))))", cwd=tmp_path)
    assert imported.stdout.strip() == "[]", imported.stdout        # a ROS-free import stays ROS-free
    run(clean / "bin" / "experiment", "--iterations", "1", "--trials", "1", "--eval-steps", "0", "--out", "out",
        cwd=tmp_path)
    assert (tmp_path / "out" / "table1.md").is_file()
    run(python, "-m", "pip", "install", "--quiet", TORCH, f"{source}[peers]", cwd=tmp_path)
    ran = run(python, "-c", readme_shield_example(1_024), cwd=tmp_path, timeout=600)
    assert re.search(r"\d+ training collisions, \d+ forward moves replaced", ran.stdout), ran.stdout
    assert (tmp_path / "shield_checkpoint" / "checkpoint.pt").is_file()
    assert sys.prefix != str(clean)
