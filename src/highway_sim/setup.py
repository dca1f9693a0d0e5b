from setuptools import find_packages, setup

package_name = "highway_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "README.md"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="IBRL maintainers",
    maintainer_email="ibrl@example.com",
    description="2-D highway simulator for lane following (ROS 2 nodes, ROS-free core).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "highway_sim_node = highway_sim.sim_node:main",
            "handcoded_controller_node = highway_sim.handcoded_node:main",
            "tracking_controller_node = highway_sim.traffic.tracking_node:main",
        ],
        # reference controllers the IBRL controller composes by name (ibrl_controller.lane_keepers)
        "ibrl_controller.lane_keepers": [
            "handcoded = highway_sim.handcoded:HandcodedController",
            "stanley = highway_sim.classic:StanleyController",
            "pure_pursuit = highway_sim.classic:PurePursuitController",
            "lqr = highway_sim.classic:LQRController",
        ],
    },
)
