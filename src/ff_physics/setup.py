from setuptools import find_packages, setup

PACKAGE = "ff_physics"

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
    maintainer="ff developers",
    maintainer_email="ff-dev@example.com",
    description="A MuJoCo physics plant of the free-floating chaser and the target, built from the suite's URDFs.",
    license="Apache-2.0",
    # ff_sim's plant:=mujoco (ff_kinematics.simulation.plant_class): registered here, so that ff_kinematics,
    # the layer below, runs this plant without importing it.
    entry_points={"ff_kinematics.plants": [f"mujoco = {PACKAGE}.plant:MujocoSimulation"]},
)
