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
