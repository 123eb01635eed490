"""Finding installed node executables the way ``ros2 run`` does (ament index)."""

from __future__ import annotations

import os
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_prefix

from wifi_nmpc_common.errors import WifiNmpcError


def find_executable(package: str, executable: str) -> Path:
    """Return ``<prefix>/lib/<package>/<executable>`` of an installed package.

    Raises:
        WifiNmpcError: the package is not in the ament index (AMENT_PREFIX_PATH)
            or has no such executable.
    """
    try:
        prefix = Path(get_package_prefix(package))
    except (PackageNotFoundError, KeyError, ValueError) as error:
        searched = os.environ.get("AMENT_PREFIX_PATH", "<unset>")
        raise WifiNmpcError(
            f"package {package!r} is not in the ament index (AMENT_PREFIX_PATH={searched}); "
            "run `make bootstrap` and `source env.sh`, or source a colcon install"
        ) from error
    path = prefix / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise WifiNmpcError(f"package {package!r} has no executable {executable!r} at {path}")
    return path
