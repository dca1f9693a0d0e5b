from setuptools import find_packages, setup

package_name = "ibrl_controller"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["fastdds_loopback.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "README.md"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="IBRL maintainers",
    maintainer_email="ibrl@example.com",
    description="Instance-based RL vehicle controller (ROS 2 nodes, ROS-free learner).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ibrl_controller_node = ibrl_controller.controller_node:main",
            "planner_node = ibrl_controller.planner_node:main",
            "ibrl = ibrl_controller.cli:main",
            "recorder_node = ibrl_controller.bag.recorder_node:main",
            "player_node = ibrl_controller.bag.player_node:main",
        ],
    },
)
