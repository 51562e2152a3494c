from glob import glob

from setuptools import find_packages, setup

PACKAGE = "quad_model"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/vehicles", glob("config/vehicles/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Pure quadrotor model (vehicles as data: config/vehicles/*.yaml) and batch simulator",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "bebop_batch_sim = quad_model.cli:main",
    ]},
)
