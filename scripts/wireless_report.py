#!/usr/bin/env python3
"""The wireless-aware controller's headline table on paired draws (see ``--help``).

Thin entry point; the work is :func:`wifi_nmpc_bringup.experiments.wireless.main`.
"""

from __future__ import annotations

import sys

from wifi_nmpc_bringup.experiments.wireless import main

if __name__ == "__main__":
    sys.exit(main())
