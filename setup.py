"""Python packaging of loadcarriage_ros (the messages are built by CMakeLists.txt).

The version has one source: ``__version__`` in loadcarriage_ros/__init__.py (package.xml carries
the same number; test/test_package_meta.py checks they agree).
"""

import re
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).resolve().parent
PACKAGE = "loadcarriage_ros"
#: the graph's node roles (loadcarriage_ros.io.topics.ROLES = ros.graph.NODE_NAMES; test_package_meta checks)
NODE_ROLES = ("source", "kinematics", "pack", "inverse_dynamics", "energetics", "viz",
              "recorder", "rerun")


def _version() -> str:
    text = (HERE / PACKAGE / "__init__.py").read_text(encoding="utf-8")
    match = re.search(r'^__version__\s*=\s*["\']([^"\']+)["\']', text, re.MULTILINE)
    if not match:
        raise RuntimeError(f"{PACKAGE}/__init__.py: no __version__ = '...' line")
    return match.group(1)


setup(
    name=PACKAGE,
    version=_version(),
    description="Load-carriage biomechanics (Ren, Jones & Howard 2005) for ROS 2 Jazzy",
    license="Apache-2.0",
    python_requires=">=3.10",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    # Non-package files go where CMakeLists.txt installs them (<prefix>/share/loadcarriage_ros).
    data_files=[
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        (f"share/{PACKAGE}/msg", sorted(glob("msg/*.msg"))),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.py"))),
    ],
    install_requires=["numpy", "scipy", "PyYAML"],
    extras_require={"fast": ["numba"]},
    # the CLI, and one executable per node of the graph (``pack_node --ros-args ...``)
    entry_points={"console_scripts": ["loadcarriage = loadcarriage_ros.cli:main"] + [
        f"{role}_node = loadcarriage_ros.ros.node_main:{role}_node" for role in NODE_ROLES]},
    zip_safe=False,
)
