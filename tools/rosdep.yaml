# rosdep keys that the suite's package.xml files use and rosdistro's rosdep database does not define
# (test/test_architecture.py maps each Python import to its key). To let rosdep resolve them:
#   echo "yaml file://$PWD/tools/rosdep.yaml" > /etc/ros/rosdep/sources.list.d/50-ff.list && rosdep update
# The Makefile does not need rosdep: it installs requirements.txt into the venv.
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-lz4:
  debian: [python3-lz4]
  ubuntu: [python3-lz4]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mujoco-pip:
  debian:
    pip:
      packages: [mujoco]
  ubuntu:
    pip:
      packages: [mujoco]
python3-threadpoolctl:
  debian: [python3-threadpoolctl]
  ubuntu: [python3-threadpoolctl]
python3-zstandard:
  debian: [python3-zstandard]
  ubuntu: [python3-zstandard]
