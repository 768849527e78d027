from setuptools import Extension, find_packages, setup

PACKAGE = "uav_collision_learning"

# The LSTM's arithmetic (collision_learner/core/lstm_kernel.py loads it with ctypes), built for this machine's CPU. The
# math flags let the loops over samples vectorise, sums included, without -ffast-math's process-wide side effects;
# -fno-wrapv undoes Python's own -fwrapv, under which gcc vectorised none of them (7x slower).
LSTM_KERNEL = Extension(
    "collision_learner.core._lstm_kernel", sources=["collision_learner/core/lstm_kernel.c"], libraries=["m"],
    extra_compile_args=["-O3", "-march=native", "-fno-math-errno", "-fno-trapping-math", "-fassociative-math",
                        "-fno-signed-zeros", "-ffp-contract=fast", "-fopenmp-simd", "-fno-wrapv"])

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["uav_grid_sim", "uav_grid_sim.*", "collision_learner", "collision_learner.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", ["config/stack.yaml", "config/dynamic.yaml"]),
        (f"share/{PACKAGE}/launch", ["launch/learning.launch.py"]),
    ],
    ext_modules=[LSTM_KERNEL],
    python_requires=">=3.10",
    # What the ROS-free core, the shield and the Gymnasium environments import, so that `pip install .` alone gives
    # them; requirements.txt pins what was measured (and the CPU build of torch), scripts/setup.sh adds ROS.
    install_requires=["numpy>=1.26", "torch>=2.2", "gymnasium>=1.0", "matplotlib>=3.8", "tqdm>=4.66"],
    # bench/peers.py: the deep-RL peers; `.venv/bin/pip install -e '.[peers]'` (torch stays the pinned CPU build)
    # --cluster on experiment and the benches: `.venv/bin/pip install -e '.[cluster]'`; highway: the shield's
    # highway-env protocol and bench (scripts/setup.sh installs all three for the tests)
    extras_require={"peers": ["stable-baselines3==2.9.2"], "cluster": ["ray==2.61.0"],
                    "highway": ["highway-env==1.12.1"]},
    zip_safe=False,
    maintainer="uav_collision_learning maintainers",
    description="Self-supervised collision learning for a simulated UAV (ROS 2 Jazzy, Python)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "experiment = collision_learner.experiment.entry:experiment",
            "grid_sim = uav_grid_sim.ros.entry:grid_sim",
            "learner = collision_learner.ros.entry:learner",
            "lifecycle_manager = collision_learner.ros.entry:lifecycle_manager",
            "random_walk = collision_learner.ros.entry:random_walk",
            "record = collision_learner.ros.entry:record",
            "rerun_viz = collision_learner.ros.entry:rerun_viz",
            "safety_filter = collision_learner.ros.entry:safety_filter",
            "salvage_bag = collision_learner.ros.recording:salvage_main",
            "stack = collision_learner.ros.entry:stack",
            "teleop_key = collision_learner.ros.entry:teleop_key",
        ],
    },
)
