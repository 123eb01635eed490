#!/usr/bin/env python3
"""The main demo (``make demo``).

Foundation stage: starts the three nodes from the ament index (the executables
``ros2 run`` starts), waits until all are on the graph, and stops them cleanly.
"""

from __future__ import annotations

import os
import sys

from wifi_nmpc_common.ament import find_executable
from wifi_nmpc_common.errors import WifiNmpcError
from wifi_nmpc_common.processes import start_process, stop_process
from wifi_nmpc_common.ros_graph import wait_for_nodes

NODES = [
    ("wifi_mpc_controller", "controller_node", "controller"),
    ("wifi6_link_emulator", "link_emulator_node", "link_emulator"),
    ("unicycle_sim", "plant_node", "plant"),
]


def main() -> int:
    """Start the graph, check it, stop it; return the exit code."""
    domain_id = int(os.environ.get("ROS_DOMAIN_ID", "42"))
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id)}
    try:
        started = [
            start_process(name, [str(find_executable(pkg, exe))], env=env)
            for pkg, exe, name in NODES
        ]
    except WifiNmpcError as error:
        print(f"demo: {error}", file=sys.stderr)
        return 1
    try:
        seen = wait_for_nodes([name for _, _, name in NODES], domain_id=domain_id)
        print(f"demo: nodes on the graph (ROS_DOMAIN_ID={domain_id}): {sorted(seen)}")
    finally:
        codes = [stop_process(process) for process in started]
    missing = {name for _, _, name in NODES} - seen
    if missing or any(code not in (0, -2) for code in codes):
        print(f"demo: failed (missing {sorted(missing)}, exit codes {codes})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
