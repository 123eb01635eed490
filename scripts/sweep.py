#!/usr/bin/env python3
"""Regime map over a grid of scenario keys (``sweep --help``); the console script's module."""

import sys

from wifi_nmpc_bringup.experiments.sweep import main

if __name__ == "__main__":
    sys.exit(main())
