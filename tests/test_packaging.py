"""The ament_python packages build with colcon and run as `ros2 run` would run them."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import pytest

from wifi_nmpc_common.ros_graph import wait_for_nodes

REPO_ROOT = Path(__file__).resolve().parents[1]
NODE_EXECUTABLES = {
    "wifi6_link_emulator": {"link_emulator_node": "link_emulator"},
    "unicycle_sim": {"plant_node": "plant"},
    "wifi_mpc_controller": {"controller_node": "controller"},
}
PACKAGES = sorted(p.parent.name for p in REPO_ROOT.glob("src/*/package.xml"))


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_is_format_3_ament_python(package: str) -> None:
    root = ET.parse(REPO_ROOT / "src" / package / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == package
    assert root.findtext("export/build_type") == "ament_python"
    assert root.findall("exec_depend"), "no exec_depend"
    assert root.findall("test_depend"), "no test_depend"
    assert (REPO_ROOT / "src" / package / "resource" / package).is_file()
    setup_cfg = (REPO_ROOT / "src" / package / "setup.cfg").read_text()
    assert f"install_scripts=$base/lib/{package}" in setup_cfg


@pytest.fixture(scope="module")
def colcon_install(
    tmp_path_factory: pytest.TempPathFactory, colcon_build: Callable[..., Path]
) -> Path:
    """`colcon build` of ros2_ws into a temporary directory; returns the install base."""
    base = tmp_path_factory.mktemp("colcon")
    return colcon_build(REPO_ROOT / "ros2_ws", base, timeout=600.0)


@pytest.mark.parametrize("package", PACKAGES)
def test_colcon_installs_package_into_ament_index(colcon_install: Path, package: str) -> None:
    prefix = colcon_install / package
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).is_file()
    assert (prefix / "share" / package / "package.xml").is_file()
    for executable in NODE_EXECUTABLES.get(package, {}):
        path = prefix / "lib" / package / executable
        assert path.is_file() and path.stat().st_mode & 0o111, f"{path} is not executable"


@pytest.mark.ros
@pytest.mark.parametrize(
    ("package", "executable", "node_name"),
    [(p, e, n) for p, nodes in NODE_EXECUTABLES.items() for e, n in nodes.items()],
)
def test_installed_executable_starts_a_node(
    colcon_install: Path,
    processes,
    ros_domain_id: int,
    package: str,
    executable: str,
    node_name: str,
) -> None:
    path = colcon_install / package / "lib" / package / executable
    process = processes.start(executable, [str(path)])
    seen = wait_for_nodes([node_name], domain_id=ros_domain_id, timeout=30.0)
    assert node_name in seen, f"graph has {sorted(seen)}; log:\n{process.log_text()}"
    assert process.returncode is None, process.log_text()
