from glob import glob

from setuptools import find_packages, setup

PACKAGE = "state_estimator"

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
    description="Mocap/IMU EKF and moment-mismatch estimator with thin rclpy nodes",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ekf_node = state_estimator.ekf_node:main",
            "moment_estimator = state_estimator.moment_estimator_node:main",
        ],
        "flight_ros.nodes": [
            "ekf = state_estimator.ekf_node:EkfNode",
            "moment_estimator = state_estimator.moment_estimator_node:MomentEstimatorNode",
        ],
    },
)
