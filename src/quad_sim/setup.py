from glob import glob

from setuptools import find_packages, setup

PACKAGE = "quad_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    description="Simulated Bebop plant and mock OptiTrack",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "plant = quad_sim.plant_node:main",
            "mock_optitrack = quad_sim.mocap_node:main",
        ],
        "flight_ros.nodes": [
            "plant = quad_sim.plant_node:PlantNode",
            "mock_optitrack = quad_sim.mocap_node:MockOptitrackNode",
        ],
    },
)
