"""``orchestrate``: run one scenario through the ROS 2 graph and record it.

::

    orchestrate S2                      # simulated time (lockstep), faster than real time
    orchestrate S3 --time-mode real --duration 20
    orchestrate my_scenario.yaml --output results/graph --domain-id 42
    orchestrate S2 --dry-run            # write the run's files only (to start nodes by hand)
    orchestrate S2 --namespace /robot1                 # the robot's topics under /robot1
    orchestrate S2 --remap /cmd_vel:=/robot/cmd_vel    # a remap for every node
    orchestrate S2 --one-process        # every node in one process (fast simulated time)
    orchestrate S2 --cpu-placement auto # the controller on a CPU of its own (graph.placement)

Starts the recorder, the link emulator, the controller and the plant as
separate processes (the executables ``ros2 run`` starts, found in the ament
index; with ``--one-process`` all four in one process,
:mod:`wifi_nmpc_bringup.graph.ros_one_process`, the fast simulated-time graph), with
``--ros-args --params-file <run>/params.yaml`` generated from the
scenario (:mod:`wifi_nmpc_bringup.graph.params`). The plant ends the run after the
scenario's duration on its clock; then every process is stopped (SIGINT, then
SIGTERM, then SIGKILL). Exit status 0 when every node ran and exited cleanly,
1 when a node failed, 2 on bad input. Prints the bag's path and a one-line
summary of its metrics.

This module does not import rclpy: it watches its children through their
exit codes and log lines.
"""

from __future__ import annotations

import math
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
from wifi_nmpc_bringup.graph.placement import (
    OFF,
    ONE_PROCESS_NAME,
    Placement,
    parse_placement,
    pin_thread,
)
from wifi_nmpc_common import cli
from wifi_nmpc_common.ament import confined_environment, find_executable
from wifi_nmpc_common.dds_domain import DomainError, domain_sockets, owned_domain
from wifi_nmpc_common.errors import EXIT_BAD_INPUT, WifiNmpcError
from wifi_nmpc_common.processes import ManagedProcess, start_process, stop_process
from wifi_nmpc_common.wire import normalise_namespace

EXIT_OK, EXIT_NODE_FAILED = 0, 1

# (process name, package, executable, ready line in its log)
GRAPH_PROCESSES = (
    ("recorder", "wifi_nmpc_bringup", "recorder_node", "recording to "),
    ("link_emulator", "wifi6_link_emulator", "link_emulator_node", "ready;"),
    ("controller", "wifi_mpc_controller", "controller_node", "ready;"),
    ("plant", "unicycle_sim", "plant_node", "ready;"),
)
# --one-process: every node in one process (wifi_nmpc_bringup.graph.ros_one_process)
ONE_PROCESS = (ONE_PROCESS_NAME, "wifi_nmpc_bringup", "graph_nodes", "[recorder]: recording to ")
ONE_PROCESS_NODES = ("recorder", "link_emulator", "controller", "plant")  # logs: nodes.log
# nice value added per process in real time: the recorder is off the control path (nobody
# waits for it; reliable QoS, it catches up), so it yields the CPU to the solver. Not in
# simulated time: there the graph outruns a niced recorder, whose DDS threads then no longer
# take in what they are sent (the bag lost 10-20 % of its messages at load ~10)
NICENESS = {"recorder": 10}
SIM_NICENESS: dict[str, int] = {}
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


def run_directory(output: Path, name: str, time_mode: str | None, namespace: str = "/") -> Path:
    """``<output>/<name>[_<robot>]_<mode>_<utc stamp>_<pid>``: one run's directory."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S")
    robot = normalise_namespace(namespace).strip("/").replace("/", "_")
    label = f"{name}_{robot}" if robot else name
    return Path(output) / f"{label}_{time_mode or 'scenario'}_{stamp}_{os.getpid()}"


def graph_processes(one_process: bool = False) -> tuple[tuple[str, str, str, str], ...]:
    """(process name, package, executable, ready line) of each process, in start order."""
    return (ONE_PROCESS,) if one_process else GRAPH_PROCESSES


def prepare_graph_run(
    scenario_name: str | Path,
    output: Path,
    time_mode: str | None = None,
    duration: float | None = None,
    rollout: int = 0,
    namespace: str = "/",
    remaps: Sequence[tuple[str, str]] = (),
) -> PreparedRun:
    """Load the scenario and write its run directory (:func:`run_directory`).

    The directory holds the resolved scenario, the nodes' configuration files
    and the params file (:func:`~wifi_nmpc_bringup.graph.params.prepare_run`).
    """
    scenario = load_scenario(scenario_name)
    directory = run_directory(output, scenario.name, time_mode, namespace)
    return prepare_run(scenario, directory, time_mode, duration, rollout, namespace, remaps)


def prepare_robots(
    scenario_name: str | Path,
    output: Path,
    namespaces: Sequence[str] = ("/",),
    time_mode: str | None = None,
    duration: float | None = None,
    rollout: int = 0,
) -> list[PreparedRun]:
    """One prepared run per robot namespace (the launch file's plan).

    Robot i runs rollout ``rollout + i`` (its own random streams); each has its
    own run directory, params file and bag.
    """
    return [
        prepare_graph_run(scenario_name, output, time_mode, duration, rollout + i, namespace)
        for i, namespace in enumerate(namespaces)
    ]


def run_graph(
    scenario_name: str | Path,
    output: Path,
    time_mode: str | None = None,
    duration: float | None = None,
    domain_id: int | None = None,
    rollout: int = 0,
    timeout: float | None = None,
    progress: Callable[[str], None] | None = print,
    namespace: str = "/",
    remaps: Sequence[tuple[str, str]] = (),
    one_process: bool = False,
    placement: Placement | None = None,
) -> GraphRunResult:
    """Run a scenario through the graph, recording it; see the module docstring.

    Args:
        scenario_name: a scenario file or a shipped name (``S2``).
        output: the run directory is created under it (``<name>_<mode>_<utc stamp>``).
        time_mode: ``sim`` or ``real`` (default: the scenario's ``graph.time_mode``).
        duration: run length [s] (default: the scenario's ``steps * dt``).
        domain_id: ROS_DOMAIN_ID of the run; None: the run picks a free one. A
            domain with foreign participants is refused, and the run fails when
            a process outside it joins the domain.
        rollout: rollout index (random streams as in the batch loop).
        timeout: wall-time limit of the run [s] (default: generous for the mode).
        progress: receives one-line progress messages (None: quiet).
        namespace: the robot's namespace ("/": none): its topics resolve under it.
        remaps: ``(from, to)`` topic remaps passed to every node (``-r from:=to``).
        one_process: every node in one process (:mod:`~wifi_nmpc_bringup.graph.ros_one_process`).
        placement: CPU sets of the controller and the other nodes (orchestrate's own
            thread runs on the others' during the run); None: the scheduler's
            (:mod:`~wifi_nmpc_bringup.graph.placement`).
    """
    say = progress or (lambda _text: None)
    run = prepare_graph_run(scenario_name, output, time_mode, duration, rollout, namespace, remaps)
    if timeout is None:
        run_length = float(run.parameters["plant"]["end_time"])
        timeout = run_length * (1.5 if run.graph.time_mode == "real" else 20.0) + 60.0
    processes = graph_processes(one_process)
    executables = {name: find_executable(pkg, exe) for name, pkg, exe, _ in processes}
    own_cpus = os.sched_getaffinity(0)
    with owned_domain(domain_id) as domain, cli.stop_signals_interrupt():
        try:
            if placement is not None:
                pin_thread(placement.others)
            return _run_processes(run, processes, executables, domain, timeout, say, placement)
        finally:
            pin_thread(own_cpus)


def _run_processes(
    run: PreparedRun,
    processes: Sequence[tuple[str, str, str, str]],
    executables: dict[str, Path],
    domain: int,
    timeout: float,
    say: Callable[[str], None],
    placement: Placement | None = None,
) -> GraphRunResult:
    scenario, directory = run.scenario, run.directory
    mode = run.graph.time_mode
    run_length = float(run.parameters["plant"]["end_time"])
    env = confined_environment(dict(os.environ))
    env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONUNBUFFERED"] = "1"
    result = GraphRunResult(run=run)
    started: list[ManagedProcess] = []
    say(
        f"[orchestrate] {scenario.name}: {mode} time, {run_length:g} s, "
        f"ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}, run directory {directory}"
    )
    try:
        for name, _pkg, _exe, ready in processes:
            _check_domain(domain, started)
            log_path = directory / "logs" / f"{name}.log"
            result.log_paths[name] = log_path
            if name == ONE_PROCESS[0]:  # each node's log is the process's
                result.log_paths.update(dict.fromkeys(ONE_PROCESS_NODES, log_path))
            command = [str(executables[name]), "--ros-args", *run.ros_arguments()]
            cpus = None if placement is None else placement.cpus_of(name)
            if placement is not None and name == ONE_PROCESS_NAME:  # it places its threads
                command[1:1] = ["--cpu-placement", placement.spec()]
            niceness = (SIM_NICENESS if mode == "sim" else NICENESS).get(name, 0)
            process = start_process(
                name, command, env=env, log_path=log_path, niceness=niceness, cpus=cpus
            )
            started.append(process)
            if not _wait_for_line(process, ready, run.graph.startup_timeout):
                result.failed.append(name)
                say(f"[orchestrate] {name} did not come up: {_last_line(process)}")
                return result
            say(f"[orchestrate] {name} up")
        plant = started[-1]
        begin = time.monotonic()
        last_report = last_check = begin
        while plant.returncode is None:
            crashed = [p.name for p in started[:-1] if p.returncode is not None]
            if crashed:
                result.failed.extend(crashed)
                say(f"[orchestrate] {', '.join(crashed)} exited early")
                break
            now = time.monotonic()
            if now - last_check >= 1.0:  # a foreign participant fails the run
                last_check = now
                _check_domain(domain, started)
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
        # Ctrl-C, SIGTERM, SIGHUP: the children run in their own sessions; stop
        # them as below, bag intact
        result.failed.append("interrupted")
        say("[orchestrate] interrupted; stopping the graph")
    except DomainError as error:
        result.failed.append("domain")
        say(f"[orchestrate] {error}; stopping the graph")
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


def _check_domain(domain: int, started: Sequence[ManagedProcess]) -> None:
    """Raise :class:`DomainError` when a process outside the run is on its domain."""
    foreign = domain_sockets(domain, [os.getpid(), *(p.popen.pid for p in started)])
    if foreign:
        raise DomainError(
            f"a process outside the run joined ROS domain {domain} (UDP ports {foreign[:3]})"
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line, run the scenario through the graph, summarise the bag."""
    parser = cli.ArgumentParser(prog="orchestrate", description=__doc__.splitlines()[0])
    parser.add_argument("scenario", help="scenario file or shipped name (S1 ... S4d)")
    parser.add_argument("--output", type=Path, default=Path("results/graph"))
    parser.add_argument("--time-mode", choices=("sim", "real"), default=None)
    parser.add_argument("--duration", type=float, default=None, help="run length [s]")
    parser.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS_DOMAIN_ID [0, 232] (default: a free one; a domain in use is refused)",
    )
    parser.add_argument("--rollout", type=int, default=0, help="rollout index (random streams)")
    parser.add_argument("--timeout", type=float, default=None, help="wall-time limit [s]")
    parser.add_argument(
        "--dry-run", action="store_true", help="write the run's files, print them, start nothing"
    )
    parser.add_argument("--namespace", default="/", help="the robot's ROS namespace (/robot1)")
    parser.add_argument(
        "--remap",
        action="append",
        default=[],
        metavar="FROM:=TO",
        help="topic remap for every node, e.g. /cmd_vel:=/robot/cmd_vel (repeatable)",
    )
    parser.add_argument(
        "--one-process",
        action="store_true",
        help="run every node in one process (fast simulated time)",
    )
    parser.add_argument(
        "--cpu-placement",
        default=OFF,
        metavar="SPEC",
        help="off (default) | auto | CONTROLLER[:OTHERS] CPU lists, e.g. 1:0: the controller "
        "on CPUs of its own (wifi_nmpc_bringup.graph.placement)",
    )
    args = parser.parse_args(argv)
    remaps = []
    for rule in args.remap:
        source, sep, target = rule.partition(":=")
        if not sep or not source or not target:
            print(f"orchestrate: --remap must be FROM:=TO, got {rule!r}", file=sys.stderr)
            return EXIT_BAD_INPUT
        remaps.append((source, target))
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print(
            f"orchestrate: --domain-id must be in [0, 232], got {args.domain_id}", file=sys.stderr
        )
        return EXIT_BAD_INPUT
    if args.duration is not None and not 0.0 < args.duration < math.inf:
        print(
            f"orchestrate: --duration must be in (0, inf) s, got {args.duration}", file=sys.stderr
        )
        return EXIT_BAD_INPUT
    if args.timeout is not None and not 0.0 < args.timeout < math.inf:
        return cli.fail("orchestrate", f"--timeout must be in (0, inf) s, got {args.timeout}")
    if args.rollout < 0:
        print(f"orchestrate: --rollout must be in [0, inf), got {args.rollout}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        placement = parse_placement(args.cpu_placement, field="--cpu-placement")
    except WifiNmpcError as error:
        return cli.fail("orchestrate", str(error))
    if args.dry_run:
        try:
            cli.check_output_directory("--output", args.output)
            run = prepare_graph_run(
                args.scenario,
                args.output,
                args.time_mode,
                args.duration,
                args.rollout,
                args.namespace,
                remaps,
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
        cli.check_output_directory("--output", args.output)
        result = run_graph(
            args.scenario,
            args.output,
            args.time_mode,
            args.duration,
            args.domain_id,
            args.rollout,
            args.timeout,
            namespace=args.namespace,
            remaps=remaps,
            one_process=args.one_process,
            placement=placement,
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
