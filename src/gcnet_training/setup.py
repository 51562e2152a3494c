from glob import glob

from setuptools import find_packages, setup

PACKAGE = "gcnet_training"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["models/*.onnx", "models/*.md"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    description="Offline pipeline: energy-optimal OCP, datasets, G&amp;CNet training, ONNX export, evaluation (no rclpy).",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "gcnet-dataset = gcnet_training.dataset_cli:main",
        "gcnet-train = gcnet_training.train_cli:main",
        "gcnet-eval = gcnet_training.evaluate_cli:main",
        "gcnet-export = gcnet_training.export:main",
        "gcnet-ship = gcnet_training.model_card:main",
        "gcnet-make = gcnet_training.make:main",
    ]},
)
