from setuptools import setup

PACKAGE = "uav_collision_common"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    package_data={PACKAGE: ["fastdds_profiles.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    python_requires=">=3.10",
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="uav_collision_learning maintainers",
    description="The interface table, endpoints, settings and node runner every uav_collision_learning node shares",
    license="Apache-2.0",
)
