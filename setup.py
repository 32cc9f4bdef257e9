"""Packaging of ftop_ros: the ftop_core library and the ftop_ros nodes (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE_NAME = "ftop_ros"

# Console scripts. Nodes are added here as `name = ftop_ros.module:main`.
CONSOLE_SCRIPTS = [
    "ftop = ftop_core.cli:console",
    "planner_node = ftop_ros.planner_node:main",
    "estimator_node = ftop_ros.estimator_node:main",
    "synthetic_field = ftop_ros.synthetic_field:main",
    "sitl_vehicle = ftop_ros.sitl_vehicle:main",
    "ftop_demo = ftop_ros.demo:main",
    "recorder_node = ftop_ros.recorder_node:main",
    "tracker_node = ftop_ros.tracker_node:main",
]

setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(
        include=["ftop_core", "ftop_core.*", "ftop_ros", "ftop_ros.*"], exclude=["tests", "tests.*"]
    ),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
        (f"share/{PACKAGE_NAME}/config", sorted(glob("config/*.yaml") + glob("config/*.rviz"))),
        (f"share/{PACKAGE_NAME}/config/scenarios", sorted(glob("config/scenarios/*.yaml"))),
        (f"share/{PACKAGE_NAME}/launch", sorted(glob("launch/*.py"))),
    ],
    # Runtime dependencies come from package.xml (rosdep) or requirements.txt (pip).
    install_requires=["setuptools"],
    # `pip install ftop_ros[dask]`: `ftop experiment --scheduler ADDRESS` on a Dask cluster
    extras_require={"dask": ["dask>=2024.1", "distributed>=2024.1"]},
    zip_safe=True,
    maintainer="ftop maintainers",
    maintainer_email="ftop@example.com",
    description="f-TOP persistent monitoring planner for UAVs (core library and ROS 2 nodes)",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
