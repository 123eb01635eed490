"""The layering rule: importing a core module never imports rclpy or a message package."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
ROS_LAYER_SUFFIX = "_node"
ROS_LAYER_PREFIX = "ros_"
FORBIDDEN = (
    "rclpy",
    "geometry_msgs",
    "nav_msgs",
    "std_msgs",
    "visualization_msgs",
    "rosgraph_msgs",
    "diagnostic_msgs",
    "builtin_interfaces",
)


def core_modules() -> list[str]:
    """Every module of src/<pkg>/<pkg>/ outside the ROS layer (*_node.py, ros_*.py)."""
    names = []
    for package_xml in sorted(REPO_ROOT.glob("src/*/package.xml")):
        package_root = package_xml.parent
        for path in sorted((package_root / package_root.name).rglob("*.py")):
            if path.stem.endswith(ROS_LAYER_SUFFIX) or path.stem.startswith(ROS_LAYER_PREFIX):
                continue
            parts = list(path.relative_to(package_root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            names.append(".".join(parts))
    return names


def test_core_modules_are_found() -> None:
    modules = core_modules()
    assert "wifi_nmpc_common.errors" in modules
    assert all(not m.endswith("_node") for m in modules)


@pytest.mark.parametrize("module", core_modules())
def test_core_module_does_not_import_ros(module: str) -> None:
    code = (
        "import importlib, json, sys\n"
        f"importlib.import_module({module!r})\n"
        f"print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r})))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=120
    )
    assert result.returncode == 0, result.stderr
    loaded = json.loads(result.stdout.strip().splitlines()[-1])
    assert loaded == [], f"{module} imports {loaded}"
