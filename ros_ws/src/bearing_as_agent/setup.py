"""ament_python package bearing_as_agent (colcon needs a setup.py; pip installs it editable in the venv)."""
from setuptools import find_packages, setup

package_name = "bearing_as_agent"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    # numpy/scipy/... are declared in package.xml (rosdep) and pinned in requirements/constraints.txt
    # (venv); listing them here would make pip fight apt's copies on the apt path.
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="bearing-as",
    maintainer_email="bearing-as@example.invalid",
    description="Distributed active sensing for bearing formations: core maths, per-drone agent, rclpy node.",
    license="MIT",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "agent_node = bearing_as_agent.agent_node:main",
            "agent_group = bearing_as_agent.agent_group:main",
        ],
    },
)
