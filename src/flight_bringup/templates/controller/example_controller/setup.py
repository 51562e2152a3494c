from setuptools import find_packages, setup

PACKAGE = "example_controller"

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
    description="A controller plug-in of the flight stack (made from its template)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [f"{PACKAGE} = {PACKAGE}.node:main"],       # ros2 run / one process per node
        "flight_ros.nodes": [f"{PACKAGE} = {PACKAGE}.node:ExampleNode"],  # the node, by name
        # the scenario's controller type -> its section (controller: {type: example, ...})
        "flight_stack.controllers": [f"example = {PACKAGE}.scenario_section:ExampleControl"],
    },
)
