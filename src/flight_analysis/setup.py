from glob import glob

from setuptools import find_packages, setup

PACKAGE = "flight_analysis"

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
    description="Bag reading, flight metrics, plots and reports",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "flight-analysis = flight_analysis.cli:main",
    ]},
)
