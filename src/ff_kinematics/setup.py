from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ff_kinematics"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["urdf/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/urdf", glob(f"{PACKAGE}/urdf/*.urdf")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="ff developers",
    maintainer_email="ff-dev@example.com",
    description="Free-floating robot kinematics and the kinematics and simulator nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"kinematics_node = {PACKAGE}.nodes.kinematics_node:main",
            f"sim_node = {PACKAGE}.nodes.sim_node:main",
            f"scripted_joint_motion = {PACKAGE}.nodes.scripted_joint_motion:main",
        ],
        # The plants ff_sim can run (ff_kinematics.simulation.plant_class); ff_physics registers "mujoco".
        "ff_kinematics.plants": [f"kinematic = {PACKAGE}.simulation:Simulation"],
    },
)
