"""ament_python package bearing_as_sim (colcon needs a setup.py; pip installs it editable in the venv)."""
import os
from glob import glob

from setuptools import find_packages, setup

package_name = "bearing_as_sim"


def share_dir(name):
    """(install dir, files) for a data folder; .gitkeep placeholders are not installed."""
    files = [f for f in glob(os.path.join(name, "*")) if os.path.isfile(f) and not f.endswith(".gitkeep")]
    return (os.path.join("share", package_name, name), files)


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        share_dir("launch"),
        share_dir("rviz"),
        share_dir("config"),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="bearing-as",
    maintainer_email="bearing-as@example.invalid",
    description="Simulators, experiment CLI, ROS bringup, benchmarks and figures of bearing-as.",
    license="MIT",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "sim_node = bearing_as_sim.sim_node:main",
            "bringup = bearing_as_sim.bringup:main",
            "experiment = bearing_as_sim.experiment:main",
            "bench = bearing_as_sim.bench.__main__:main",
            "inspect = bearing_as_sim.inspect:main",
        ],
    },
)
