from setuptools import find_packages, setup

PACKAGE = "flight_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    description="The one ROS layer of the flight graph: QoS, messages, stamp join, node runner and container",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
        "flight_container = flight_ros.container:main",
    ]},
)
