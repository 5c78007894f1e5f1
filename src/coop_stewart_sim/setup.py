"""ament_python build of coop_stewart_sim (numeric core in model/, ROS nodes in nodes/)."""

from setuptools import find_packages, setup

PACKAGE = "coop_stewart_sim"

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
    description="Platform, object and grasp physics of the cooperative Stewart platform system.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "platform = coop_stewart_sim.nodes.platform_node:main",
            "object_world = coop_stewart_sim.nodes.object_world_node:main",
        ]
    },
)
