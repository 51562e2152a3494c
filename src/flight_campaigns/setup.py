from glob import glob

from setuptools import find_packages, setup

PACKAGE = "flight_campaigns"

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
    description="Campaigns over the flight graph: the paper's experiments, reliability, robustness maps, verdict rules",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "flight-experiment = flight_campaigns.experiments:main",
            "flight-reliability = flight_campaigns.reliability:main",
            "flight-robustness = flight_campaigns.robustness:main",
        ],
    },
)
