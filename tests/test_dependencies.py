"""package.xml is the truth: every import of a package is declared, nothing declared is unused.

Each package's modules (and its launch files) are parsed with ``ast``; every
top-level module they import, outside the standard library and the package
itself, must be a ``<depend>`` or ``<exec_depend>`` of its package.xml under its
rosdep key (:data:`ROSDEP_KEYS`; ROS packages and our own are keyed by their
own name), and every such declaration must be imported somewhere. A message
type named in a string (``"nav_msgs/msg/Odometry"``: the link emulator, the
recorder and the replay import types by name) counts as an import of its package.
"""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent.name for p in REPO_ROOT.glob("src/*/package.xml"))

# import name -> rosdep key (rosdistro's rosdep/python.yaml). Keys ending in -pip
# (and mcap-ros2-support, a pip key whose package depends on mcap) are installed
# by `rosdep install` with pip; requirements-ros.txt pins the same packages.
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "matplotlib": "python3-matplotlib",
    "yaml": "python3-yaml",
    "casadi": "casadi-pip",
    "rosbags": "python3-rosbags-pip",
    "mcap": "mcap-ros2-support",
}


TYPE_NAME = re.compile(r"^([a-z][a-z0-9_]*)/msg/[A-Z][A-Za-z0-9]*$")


def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            match = TYPE_NAME.match(node.value)
            if match:
                names.add(match.group(1))
        elif isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def package_sources(package: str) -> list[Path]:
    """The package's modules and its launch files (what runs when it is installed)."""
    root = REPO_ROOT / "src" / package
    return sorted((root / package).rglob("*.py")) + sorted(root.glob("launch/*.py"))


def required_keys(package: str) -> dict[str, set[str]]:
    """rosdep key -> the files importing it, for every non-stdlib import of ``package``."""
    keys: dict[str, set[str]] = {}
    for path in package_sources(package):
        for name in _imported_modules(path):
            if name in sys.stdlib_module_names or name in (package, "__future__"):
                continue
            keys.setdefault(ROSDEP_KEYS.get(name, name), set()).add(
                str(path.relative_to(REPO_ROOT))
            )
    return keys


def declared_keys(package: str) -> set[str]:
    """The ``<depend>`` and ``<exec_depend>`` keys of ``package``'s package.xml."""
    root = ET.parse(REPO_ROOT / "src" / package / "package.xml").getroot()
    return {
        (element.text or "").strip()
        for tag in ("depend", "exec_depend")
        for element in root.findall(tag)
    }


def test_the_scan_sees_the_imports() -> None:
    keys = required_keys("wifi_mpc_controller")
    assert "casadi-pip" in keys and "rclpy" in keys and "wifi_nmpc_common" in keys
    assert "math" not in keys and "wifi_mpc_controller" not in keys


@pytest.mark.parametrize("package", PACKAGES)
def test_every_import_is_declared(package: str) -> None:
    required = required_keys(package)
    missing = {key: sorted(files) for key, files in required.items()}
    for key in declared_keys(package):
        missing.pop(key, None)
    assert not missing, f"{package}/package.xml lacks <exec_depend> for {missing}"


@pytest.mark.parametrize("package", PACKAGES)
def test_nothing_declared_is_unused(package: str) -> None:
    unused = declared_keys(package) - set(required_keys(package))
    assert not unused, f"{package}/package.xml declares {sorted(unused)}, imported nowhere"


def _pins(path: Path) -> dict[str, str]:
    pins = {}
    for line in path.read_text().splitlines():
        text = line.split("#", 1)[0].strip()
        if "==" in text:
            name, version = text.split("==", 1)
            pins[name.split("[")[0].strip().lower()] = version.strip()
    return pins


def test_pip_keys_are_pinned_as_in_the_lock_file() -> None:
    """requirements-ros.txt (full ROS install) pins the pip keys as requirements.txt does."""
    ros = _pins(REPO_ROOT / "requirements-ros.txt")
    lock = _pins(REPO_ROOT / "requirements.txt")
    assert {"casadi", "rosbags", "mcap", "mcap-ros2-support"} <= set(ros)
    assert {name: lock.get(name) for name in ros} == ros
    assert not any(name.startswith(("ros-jazzy-", "colcon")) for name in ros)
