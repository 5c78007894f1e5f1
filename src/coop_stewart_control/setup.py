"""ament_python build of coop_stewart_control (numeric core in core/, ROS nodes in nodes/)."""

from setuptools import find_packages, setup

PACKAGE = "coop_stewart_control"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="coop_stewart maintainers",
    maintainer_email="maintainers@coop-stewart.org",
    description="Adaptive position control, internal-force control and coordinator.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "position_controller = coop_stewart_control.nodes.position_controller_node:main",
            "internal_force_controller = "
            "coop_stewart_control.nodes.internal_force_controller_node:main",
            "coordinator = coop_stewart_control.nodes.coordinator_node:main",
        ]
    },
)
