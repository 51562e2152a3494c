from glob import glob

from setuptools import find_packages, setup

PACKAGE = "gcnet_controller"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["models/*.onnx", "models/*.md", "models/*.h", "models/*.c"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    description="G&amp;CNet runtime policy (ONNX), waypoint logic and the controller node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "gcnet_controller = gcnet_controller.node:main",
        ],
        "flight_stack.controllers": [
            "gcnet = gcnet_controller.scenario_section:GcnetControl",
        ],
        "flight_ros.nodes": [
            "gcnet_controller = gcnet_controller.node:GcnetNode",
        ],
    },
)
