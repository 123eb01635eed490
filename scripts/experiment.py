#!/usr/bin/env python3
"""Batch experiment of paper section VI: Table II and Figs. 1-4 (see ``--help``).

Thin entry point; the work is :func:`wifi_nmpc_bringup.experiments.run.experiment`.
"""

from __future__ import annotations

import sys

from wifi_nmpc_bringup.experiments.run import main

if __name__ == "__main__":
    sys.exit(main())
