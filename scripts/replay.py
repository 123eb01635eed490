#!/usr/bin/env python3
"""Thin entry point of the `replay` command (see its --help)."""

from __future__ import annotations

import sys

from wifi_nmpc_bringup.graph.ros_replay import main

if __name__ == "__main__":
    sys.exit(main())
