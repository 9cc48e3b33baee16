"""ament_python package definition: `colcon build` and `pip install .` both use it."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "finger_tap"

#: Executables, one per node plus the `finger-tap` CLI (installed to lib/finger_tap for `ros2 run`).
CONSOLE_SCRIPTS = [
    "finger-tap = finger_tap.cli:entry",
    "excitation_generator = finger_tap.nodes.excitation_generator:main",
    "simulator = finger_tap.nodes.simulator:main",
    "optimizer = finger_tap.nodes.optimizer:main",
    "recorder = finger_tap.nodes.recorder:main",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "benchmarks"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="finger_tap developers",
    maintainer_email="finger-tap@example.org",
    description="Musculoskeletal simulation and optimal control of rapid index-finger tapping",
    license="Apache-2.0",
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
