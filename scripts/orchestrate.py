#!/usr/bin/env python3
"""Thin entry point of the `orchestrate` command (see its --help)."""

from __future__ import annotations

import sys

from wifi_nmpc_bringup.graph.orchestrate import main

if __name__ == "__main__":
    sys.exit(main())
