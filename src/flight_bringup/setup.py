from glob import glob

from setuptools import find_packages, setup

PACKAGE = "flight_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    description="Scenarios, launcher and bag recorder of the flight graph",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder = flight_bringup.recorder_node:main",
            "replay = flight_bringup.replay_node:main",
            "rogue_commander = flight_bringup.rogue_node:main",
            "flight-run = flight_bringup.cli:main",
            "flight-new-controller = flight_bringup.new_controller:main",
        ],
        "flight_ros.nodes": [
            "recorder = flight_bringup.recorder_node:RecorderNode",
            "replay = flight_bringup.replay_node:ReplayNode",
            "rogue_commander = flight_bringup.rogue_node:RogueCommander",
        ],
    },
)
