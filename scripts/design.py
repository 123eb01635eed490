"""Design report from latency statistics (see ``wifi_nmpc_bringup.design``)."""

from __future__ import annotations

import sys

from wifi_nmpc_bringup.design import main

if __name__ == "__main__":
    sys.exit(main())
