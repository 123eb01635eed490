"""Design report from latency statistics (see ``wifi_mpc_controller.design``)."""

from __future__ import annotations

import sys

from wifi_mpc_controller.design import main

if __name__ == "__main__":
    sys.exit(main())
