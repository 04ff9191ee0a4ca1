from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ff_planner"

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
    description="Optimal initial configuration of a free-floating chaser (paper section 5).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"planner_node = {PACKAGE}.nodes.planner_node:main",
        ],
    },
)
