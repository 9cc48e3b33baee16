# rosdep keys for the PyPI packages finger_tap needs that ros/rosdistro (rosdep/python.yaml) has no key
# for yet (checked against rosdistro HEAD on 2026-12-16: it has python3-numba, mcap-ros2-support,
# casadi-pip and python3-rosbags-pip, used as they are; for dask, distributed, SALib and pyarrow, checked at
# rosdistro 8468e88, it has none). Add this file as a rosdep source:
#   echo "yaml file://$PWD/rosdep/finger_tap.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-finger-tap.list
#   rosdep update && rosdep install --from-paths src --ignore-src -y
# Names follow rosdistro's convention for pip-only packages (python3-<name>-pip). Versions are pinned
# in requirements.txt.
python3-cma-pip:
  debian:
    pip:
      packages: [cma]
  ubuntu:
    pip:
      packages: [cma]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-rerun-sdk-pip:
  debian:
    pip:
      packages: [rerun-sdk]
  ubuntu:
    pip:
      packages: [rerun-sdk]
python3-threadpoolctl-pip:
  debian:
    pip:
      packages: [threadpoolctl]
  ubuntu:
    pip:
      packages: [threadpoolctl]
python3-salib-pip:
  debian:
    pip:
      packages: [salib]
  ubuntu:
    pip:
      packages: [salib]
python3-dask-pip:
  debian:
    pip:
      packages: [dask]
  ubuntu:
    pip:
      packages: [dask]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
