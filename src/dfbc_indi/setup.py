from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dfbc_indi"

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
    zip_safe=True,
    description="DFBC baseline: minimum-snap planner and INDI tracker (pure) with a thin node",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "dfbc_indi = dfbc_indi.node:main",
            "dfbc-sweep = dfbc_indi.sweep:main",
        ],
        "flight_stack.controllers": [
            "dfbc = dfbc_indi.scenario_section:DfbcControl",
        ],
        "flight_ros.nodes": [
            "dfbc_indi = dfbc_indi.node:DfbcNode",
        ],
    },
)
