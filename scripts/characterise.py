"""Characterise the 802.11ax latency model: Table I, Fig. 1, Fig. 2, the resonance ratio.

    python scripts/characterise.py [--step-ms 5] [--packets 2000] [--seed 1] [--out DIR]

Thin entry point of ``wifi6_link_emulator.characterise`` (also the console
script ``characterise``).
"""

from __future__ import annotations

import sys

from wifi6_link_emulator.characterise import main

if __name__ == "__main__":
    sys.exit(main())
