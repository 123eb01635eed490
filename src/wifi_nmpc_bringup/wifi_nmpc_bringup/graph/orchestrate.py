"""``orchestrate``: run one scenario through the ROS 2 graph and record it.

::

    orchestrate S2                      # simulated time (lockstep), faster than real time
    orchestrate S3 --time-mode real --duration 20
    orchestrate my_scenario.yaml --output results/graph --domain-id 42
    orchestrate S2 --dry-run            # write the run's files only (to start nodes by hand)

Starts the recorder, the link emulator, the controller and the plant as
separate processes (the executables ``ros2 run`` starts, found in the ament
index), with ``--ros-args --params-file <run>/params.yaml`` generated from the
scenario (:mod:`wifi_nmpc_bringup.graph.params`). The plant ends the run after the
scenario's duration on its clock; then every process is stopped (SIGINT, then
SIGTERM, then SIGKILL). Exit status 0 when every node ran and exited cleanly,
1 when a node failed, 2 on bad input. Prints the bag's path and a one-line
summary of its metrics.

This module does not import rclpy: it watches its children through their
exit codes and log lines.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_bringup.graph.params import PreparedRun, prepare_run
from wifi_nmpc_common.ament import find_executable
from wifi_nmpc_common.errors import EXIT_BAD_INPUT, WifiNmpcError
from wifi_nmpc_common.processes import ManagedProcess, start_process, stop_process

EXIT_OK, EXIT_NODE_FAILED = 0, 1

# (process name, package, executable, ready line in its log)
GRAPH_PROCESSES = (
    ("recorder", "wifi_nmpc_bringup", "recorder_node", "recording to "),
    ("link_emulator", "wifi6_link_emulator", "link_emulator_node", "ready;"),
    ("controller", "wifi_mpc_controller", "controller_node", "ready;"),
    ("plant", "unicycle_sim", "plant_node", "ready;"),
)
_PROGRESS = re.compile(r"progress: (.*)$", re.MULTILINE)


@dataclass
class GraphRunResult:
    """What one orchestrated run produced."""

    run: PreparedRun
    exit_codes: dict[str, int] = field(default_factory=dict)
    failed: list[str] = field(default_factory=list)
    wall_time: float = 0.0  # [s] from starting the plant to its end
    log_paths: dict[str, Path] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """Every node came up, the plant finished the run, every process exited cleanly."""
        return not self.failed

    @property
    def bag_path(self) -> Path:
        """The recorded bag directory."""
        return self.run.bag_path


def _wait_for_line(process: ManagedProcess, text: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in process.log_text():
            return True
        if process.returncode is not None:
            return False
        time.sleep(0.05)
    return False


def _last_line(process: ManagedProcess) -> str:
    lines = [line for line in process.log_text().splitlines() if line.strip()]
    return lines[-1] if lines else "(no output)"


def prepare_graph_run(
    scenario_name: str | Path,
    output: Path,
    time_mode: str | None = None,
    duration: float | None = None,
    rollout: int = 0,
) -> PreparedRun:
    """Load the scenario and write its run directory ``<output>/<name>_<mode>_<utc stamp>_<pid>``.

    The directory holds the resolved scenario, the nodes' configuration files
    and the params file (:func:`~wifi_nmpc_bringup.graph.params.prepare_run`).
    """
    scenario = load_scenario(scenario_name)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S")
    mode_text = time_mode or "scenario"
    directory = Path(output) / f"{scenario.name}_{mode_text}_{stamp}_{os.getpid()}"
    return prepare_run(scenario, directory, time_mode, duration, rollout)


def run_graph(
    scenario_name: str | Path,
    output: Path,
    time_mode: str | None = None,
    duration: float | None = None,
    domain_id: int | None = None,
    rollout: int = 0,
    timeout: float | None = None,
    progress: Callable[[str], None] | None = print,
) -> GraphRunResult:
    """Run a scenario through the graph, recording it; see the module docstring.

    Args:
        scenario_name: a scenario file or a shipped name (``S2``).
        output: the run directory is created under it (``<name>_<mode>_<utc stamp>``).
        time_mode: ``sim`` or ``real`` (default: the scenario's ``graph.time_mode``).
        duration: run length [s] (default: the scenario's ``steps * dt``).
        domain_id: ROS_DOMAIN_ID of the run (default: the environment's, else 0).
        rollout: rollout index (random streams as in the batch loop).
        timeout: wall-time limit of the run [s] (default: generous for the mode).
        progress: receives one-line progress messages (None: quiet).
    """
    say = progress or (lambda _text: None)
    run = prepare_graph_run(scenario_name, output, time_mode, duration, rollout)
    scenario, directory = run.scenario, run.directory
    mode = run.graph.time_mode
    run_length = float(run.parameters["plant"]["end_time"])
    if timeout is None:
        timeout = run_length * (1.5 if mode == "real" else 20.0) + 60.0
    executables = {name: find_executable(pkg, exe) for name, pkg, exe, _ in GRAPH_PROCESSES}
    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    result = GraphRunResult(run=run)
    started: list[ManagedProcess] = []
    say(
        f"[orchestrate] {scenario.name}: {mode} time, {run_length:g} s, "
        f"ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}, run directory {directory}"
    )
    try:
        for name, _pkg, _exe, ready in GRAPH_PROCESSES:
            log_path = directory / "logs" / f"{name}.log"
            result.log_paths[name] = log_path
            command = [str(executables[name]), "--ros-args", "--params-file", str(run.params_file)]
            process = start_process(name, command, env=env, log_path=log_path)
            started.append(process)
            if not _wait_for_line(process, ready, run.graph.startup_timeout):
                result.failed.append(name)
                say(f"[orchestrate] {name} did not come up: {_last_line(process)}")
                return result
            say(f"[orchestrate] {name} up")
        plant = started[-1]
        begin = time.monotonic()
        last_report = begin
        while plant.returncode is None:
            crashed = [p.name for p in started[:-1] if p.returncode is not None]
            if crashed:
                result.failed.extend(crashed)
                say(f"[orchestrate] {', '.join(crashed)} exited early")
                break
            now = time.monotonic()
            if now - begin > timeout:
                result.failed.append("plant")
                say(f"[orchestrate] timeout after {timeout:g} s wall time")
                break
            if now - last_report >= 2.0:
                last_report = now
                found = _PROGRESS.findall(plant.log_text())
                state = found[-1] if found else "starting"
                say(f"[orchestrate] {now - begin:6.1f} s wall: {state}")
            time.sleep(0.1)
        result.wall_time = time.monotonic() - begin
    except KeyboardInterrupt:
        # Ctrl-C: the children run in their own sessions; stop them as below, bag intact
        result.failed.append("interrupted")
        say("[orchestrate] interrupted; stopping the graph")
    finally:
        # the plant first (it may still run), the recorder last so it sees everything
        for process in reversed(started[1:]):
            result.exit_codes[process.name] = stop_process(process)
        if started:
            result.exit_codes[started[0].name] = stop_process(started[0], sigint_timeout=15.0)
    for name, code in result.exit_codes.items():
        if code != 0 and name not in result.failed:
            result.failed.append(name)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line, run the scenario through the graph, summarise the bag."""
    parser = argparse.ArgumentParser(prog="orchestrate", description=__doc__.splitlines()[0])
    parser.add_argument("scenario", help="scenario file or shipped name (S1 ... S4d)")
    parser.add_argument("--output", type=Path, default=Path("results/graph"))
    parser.add_argument("--time-mode", choices=("sim", "real"), default=None)
    parser.add_argument("--duration", type=float, default=None, help="run length [s]")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID [0, 232]")
    parser.add_argument("--rollout", type=int, default=0, help="rollout index (random streams)")
    parser.add_argument("--timeout", type=float, default=None, help="wall-time limit [s]")
    parser.add_argument(
        "--dry-run", action="store_true", help="write the run's files, print them, start nothing"
    )
    args = parser.parse_args(argv)
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print(
            f"orchestrate: --domain-id must be in [0, 232], got {args.domain_id}", file=sys.stderr
        )
        return EXIT_BAD_INPUT
    if args.duration is not None and not args.duration > 0.0:
        print(
            f"orchestrate: --duration must be in (0, inf) s, got {args.duration}", file=sys.stderr
        )
        return EXIT_BAD_INPUT
    if args.rollout < 0:
        print(f"orchestrate: --rollout must be in [0, inf), got {args.rollout}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.dry_run:
        try:
            run = prepare_graph_run(
                args.scenario, args.output, args.time_mode, args.duration, args.rollout
            )
        except WifiNmpcError as error:
            print(f"orchestrate: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
        print(f"scenario: {run.scenario_file}")
        for name, path in run.node_files.items():
            print(f"{name}: {path}")
        print(f"params: {run.params_file}")
        return EXIT_OK
    try:
        result = run_graph(
            args.scenario,
            args.output,
            args.time_mode,
            args.duration,
            args.domain_id,
            args.rollout,
            args.timeout,
        )
    except WifiNmpcError as error:
        print(f"orchestrate: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"bag: {result.bag_path}")
    if not result.success:
        for name in result.failed:
            log = result.log_paths.get(name)
            print(f"orchestrate: {name} failed (exit {result.exit_codes.get(name)}); log {log}")
        return EXIT_NODE_FAILED
    from wifi_nmpc_bringup.bags.analysis import analyse_bag

    try:
        analysis = analyse_bag(result.bag_path, result.run.scenario)
    except WifiNmpcError as error:
        print(f"orchestrate: the bag could not be analysed: {error}", file=sys.stderr)
        return EXIT_NODE_FAILED
    print(f"{analysis.one_line()} (wall {result.wall_time:.1f} s)")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
