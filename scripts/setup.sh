#!/usr/bin/env bash
# Sets up a project-local venv (.venv) with the pinned packages (PyTorch CPU, ROS 2 Jazzy from PyPI,
# colcon), installs this package and uav_collision_common editable, the real `ros2` command line and launch
# when their sources are beside the project (../shared/ros2cli: a full ROS install has them already), and
# builds colcon_ws (the interface package, uav_collision_common and this package, installed where `ros2 run`
# looks). Idempotent: when nothing changed it only checks.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="$PWD/.venv"
stamp="$venv/.setup-stamp"
ros2cli="$PWD/../shared/ros2cli/install.sh"
common=colcon_ws/src/uav_collision_common
want="$(cat requirements.txt setup.py setup.cfg package.xml collision_learner/core/lstm_kernel.c "$common/setup.py" "$common/package.xml" msgs/package.xml msgs/CMakeLists.txt msgs/msg/*.msg msgs/srv/*.srv \
        scripts/setup.sh | sha256sum | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x "$venv/bin/experiment" ] \
   && compgen -G "collision_learner/core/_lstm_kernel*.so" > /dev/null \
   && [ -f colcon_ws/install/setup.bash ] && { [ ! -f "$ros2cli" ] || [ -x "$venv/bin/ros2" ]; }; then
    exit 0
fi
# pip here warns about every configured local index folder that lacks a package; keep real errors only.
quiet_pip() {
    "$venv/bin/python" -m pip install --quiet "$@" 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
}
python3 -m venv "$venv"
quiet_pip -r requirements.txt
quiet_pip --editable ".[cluster,peers,highway]" --editable "$common"   # Ray, stable-baselines3, highway-env: their tests
"$venv/bin/python" scripts/fix_ros_wheel_cmake.py
if ! command -v tmux >/dev/null && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && apt-get install -y -qq tmux >/dev/null    # teleop_key's test drives a real terminal
fi
if [ -f "$ros2cli" ]; then
    # ros2, launch, launch_ros, launch_testing, tf2_msgs (about a minute)
    bash "$ros2cli" "$venv" 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
fi
(
    cd colcon_ws
    export PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv"
    colcon build --symlink-install --event-handlers console_cohesion- --cmake-args -DBUILD_TESTING=OFF > build.log 2>&1 \
        || { tail -n 40 build.log >&2; echo "colcon build failed; the whole log is colcon_ws/build.log" >&2; exit 1; }
)
echo "$want" > "$stamp"
echo "set-up done: $venv, colcon_ws/install" >&2
