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
    ],
    install_requires=["numpy", "scipy", "PyYAML"],
    entry_points={"console_scripts": ["loadcarriage = loadcarriage_ros.cli:main"]},
    zip_safe=False,
)
