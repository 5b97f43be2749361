"""One distribution for the three Python packages of regtr_ros (ament_python compatible)."""
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE_NAME = "regtr_ros"
HERE = Path(__file__).resolve().parent


def read_requirements(name: str) -> list[str]:
    """Requirement lines of ``name`` without comments or blanks."""
    lines = (HERE / name).read_text().splitlines()
    return [line.strip() for line in lines if line.strip() and not line.lstrip().startswith("#")]


setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    description="REGTR point-cloud registration for ROS 2 (pair registration and scan-to-scan odometry)",
    license="MIT",
    python_requires=">=3.11",
    packages=find_packages(include=["regtr_core*", "msg_tools*", "regtr_ros*"]),
    package_data={"regtr_core": ["weights/*.pth", "presets/*.yaml"], "regtr_ros": ["config/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE_NAME]),
        ("share/" + PACKAGE_NAME, ["package.xml"]),
        ("share/" + PACKAGE_NAME + "/launch", glob("regtr_ros/launch/*.launch.py")),
        ("share/" + PACKAGE_NAME + "/config", glob("regtr_ros/config/*.yaml") + glob("regtr_ros/config/*.xml")),
    ],
    install_requires=read_requirements("requirements.txt"),
    extras_require={"test": read_requirements("requirements-test.txt")},
    zip_safe=False,
    entry_points={
        "console_scripts": [
            "registrar = regtr_ros.registrar_node:main",
            "regtr-register = regtr_core.cli.register:main",
            "regtr-train = regtr_core.cli.train:main",
            "regtr-benchmark = regtr_core.cli.benchmark:main",
            "regtr-bag = msg_tools.cli.bag:main",
            "regtr-replay = regtr_ros.cli.replay:main",
            "regtr-eval = regtr_ros.cli.evaluate:main",
            "regtr-compare = regtr_ros.cli.compare:main",
            "regtr-demo = regtr_ros.cli.demo:main",
        ],
    },
)
