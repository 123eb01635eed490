"""Finding installed files the way ``ros2 run`` and ``ros2 launch`` do (ament index).

Executables live in ``<prefix>/lib/<package>/``; data (scenarios, configs,
launch files) in ``<prefix>/share/<package>/``, never next to a source file, so
a plain (non-editable) ``colcon build`` finds them as an editable install does.
"""

from __future__ import annotations

import os
from pathlib import Path

from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_package_share_directory,
)

from wifi_nmpc_common.errors import WifiNmpcError


def _not_indexed(package: str) -> WifiNmpcError:
    searched = os.environ.get("AMENT_PREFIX_PATH", "<unset>")
    return WifiNmpcError(
        f"package {package!r} is not in the ament index (AMENT_PREFIX_PATH={searched}); "
        "run `make bootstrap` and `source env.sh`, or source a colcon install"
    )


def share_directory(package: str) -> Path:
    """Return ``<prefix>/share/<package>`` of an installed package.

    Raises:
        WifiNmpcError: the package is not in the ament index (AMENT_PREFIX_PATH).
    """
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, KeyError, ValueError) as error:
        raise _not_indexed(package) from error


def find_executable(package: str, executable: str) -> Path:
    """Return ``<prefix>/lib/<package>/<executable>`` of an installed package.

    Raises:
        WifiNmpcError: the package is not in the ament index (AMENT_PREFIX_PATH)
            or has no such executable.
    """
    try:
        prefix = Path(get_package_prefix(package))
    except (PackageNotFoundError, KeyError, ValueError) as error:
        raise _not_indexed(package) from error
    path = prefix / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise WifiNmpcError(f"package {package!r} has no executable {executable!r} at {path}")
    return path


DDS_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
_LOOPBACK_PROFILE = Path("config") / "fastdds_loopback.xml"


def loopback_dds_profile() -> Path:
    """The Fast DDS profile confining DDS to loopback (share/wifi_nmpc_common/config).

    Found in the ament index as ``ros2`` tools would find it, else in the source tree.
    """
    try:
        share = Path(get_package_share_directory("wifi_nmpc_common"))
    except (PackageNotFoundError, KeyError, ValueError):
        share = Path(__file__).resolve().parents[1]
    path = share / _LOOPBACK_PROFILE
    if not path.is_file():
        path = Path(__file__).resolve().parents[1] / _LOOPBACK_PROFILE
    return path


def confined_environment(env: dict[str, str]) -> dict[str, str]:
    """``env`` with DDS confined to loopback, unless it names a profile of its own.

    The loopback profile restricts every transport to 127.0.0.1 and shared
    memory; the discovery range is then ``SYSTEM_DEFAULT`` (the profile's
    settings), because rmw_fastrtps's ``LOCALHOST`` range adds a UDP transport
    of its own that binds 0.0.0.0 and every interface.
    """
    if not any(env.get(name) for name in DDS_PROFILE_VARIABLES):
        profile = str(loopback_dds_profile())
        for name in DDS_PROFILE_VARIABLES:
            env[name] = profile
    if env.get(DDS_PROFILE_VARIABLES[0], "").endswith(str(_LOOPBACK_PROFILE)):
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    else:
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env
