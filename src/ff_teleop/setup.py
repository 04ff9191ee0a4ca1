from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ff_teleop"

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
    maintainer="ff developers",
    maintainer_email="ff-dev@example.com",
    description="Tele-operation of a free-floating manipulator: Twist commands to joint rates.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"teleop_node = {PACKAGE}.nodes.teleop_node:main",
            f"operator_station = {PACKAGE}.nodes.operator_station:main",
            f"keyboard_station = {PACKAGE}.nodes.keyboard_station:main",
            f"track_start = {PACKAGE}.nodes.track_start:main",
            f"predictor_node = {PACKAGE}.nodes.predictor_node:main",
        ],
    },
)
