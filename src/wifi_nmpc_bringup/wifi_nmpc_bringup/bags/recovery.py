"""``recover_bag``: rebuild a bag whose recorder was killed (SIGKILL, power loss).

The recorder flushes a complete MCAP chunk every ``flush_period`` [s] (0.5 s by
default); a killed recorder leaves a file without summary or footer and no
``metadata.yaml``. This command reads every complete record, writes a new
indexed ``.mcap`` and a fresh ``metadata.yaml`` in place, and keeps the damaged
file as ``<file>.damaged``::

    recover_bag results/graph/S2_20261213T225700
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from wifi_nmpc_bringup.bags.bagfile import RecoveryResult, recover_bag
from wifi_nmpc_common import cli
from wifi_nmpc_common.errors import EXIT_BAD_INPUT, WifiNmpcError
from wifi_nmpc_common.wire import ns_to_seconds


def run_recovery(path: Path, output: Path | None = None) -> RecoveryResult:
    """Recover bag directory ``path`` (into ``output`` when given, else in place)."""
    if not path.is_dir():
        raise WifiNmpcError(f"bag: {path} is not a directory")
    return recover_bag(path, output)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line, recover the bag, print what was recovered."""
    parser = cli.ArgumentParser(prog="recover_bag", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="bag directory of the killed recorder")
    parser.add_argument("--output", type=Path, default=None, help="write a new bag here")
    args = parser.parse_args(argv)
    try:
        if args.output is not None:
            if args.output.exists():
                raise WifiNmpcError(f"--output: {args.output} exists already, not overwriting")
            cli.check_output_directory("--output", args.output.parent)
        elif args.bag.is_dir():
            cli.check_output_directory("bag", args.bag)
        result = run_recovery(args.bag, args.output)
    except WifiNmpcError as error:
        return cli.fail("recover_bag", str(error), EXIT_BAD_INPUT)
    except OSError as error:
        return cli.fail("recover_bag", f"{error.filename}: {error.strerror}", EXIT_BAD_INPUT)
    end = f"{ns_to_seconds(result.last_time_ns):.3f} s" if result.last_time_ns is not None else "-"
    state = "truncated file" if result.truncated else "complete file"
    print(
        f"recovered {result.path}: {result.messages} messages on {result.topics} topics "
        f"up to t={end} ({state})"
    )
    if result.damaged_regions or result.lost_bytes or result.orphan_messages:
        print(
            f"lost: {result.lost_bytes} bytes in {result.damaged_regions} damaged region(s) "
            f"and an incomplete tail; {result.orphan_messages} intact messages of channels "
            "whose definition was in a damaged part"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
