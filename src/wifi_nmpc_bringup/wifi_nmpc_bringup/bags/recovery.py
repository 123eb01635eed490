"""``recover_bag``: rebuild a bag whose recorder was killed (SIGKILL, power loss).

The recorder flushes a complete MCAP chunk every ``flush_period`` [s] (0.5 s by
default); a killed recorder leaves a file without summary or footer and no
``metadata.yaml``. This command reads every complete record, writes a new
indexed ``.mcap`` and a fresh ``metadata.yaml`` in place, and keeps the damaged
file as ``<file>.damaged``::

    recover_bag results/graph/S2_20261213T225700
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from wifi_nmpc_bringup.bags.bagfile import RecoveryResult, recover_bag
from wifi_nmpc_common.errors import EXIT_BAD_INPUT, WifiNmpcError
from wifi_nmpc_common.wire import ns_to_seconds


def run_recovery(path: Path, output: Path | None = None) -> RecoveryResult:
    """Recover bag directory ``path`` (into ``output`` when given, else in place)."""
    if not path.is_dir():
        raise WifiNmpcError(f"bag: {path} is not a directory")
    return recover_bag(path, output)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line, recover the bag, print what was recovered."""
    parser = argparse.ArgumentParser(prog="recover_bag", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="bag directory of the killed recorder")
    parser.add_argument("--output", type=Path, default=None, help="write a new bag here")
    args = parser.parse_args(argv)
    try:
        result = run_recovery(args.bag, args.output)
    except WifiNmpcError as error:
        print(f"recover_bag: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    end = f"{ns_to_seconds(result.last_time_ns):.3f} s" if result.last_time_ns is not None else "-"
    state = "truncated file" if result.truncated else "complete file"
    print(
        f"recovered {result.path}: {result.messages} messages on {result.topics} topics "
        f"up to t={end} ({state})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
