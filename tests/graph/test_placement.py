"""CPU placement of the graph's processes (wifi_nmpc_bringup.graph.placement).

The rule (spec strings, errors), the exec prefix the launch file uses, the affinity of
a process orchestrate starts, and graph_nodes' per-thread split. No timing asserted.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from wifi_nmpc_bringup.graph import placement as placement_module
from wifi_nmpc_bringup.graph import ros_one_process
from wifi_nmpc_bringup.graph.orchestrate import main as orchestrate_main
from wifi_nmpc_bringup.graph.placement import (
    Placement,
    format_cpus,
    parse_cpus,
    parse_placement,
)
from wifi_nmpc_common.errors import ConfigError
from wifi_nmpc_common.processes import start_process, stop_process

FOUR = frozenset({0, 1, 2, 3})
MINE = sorted(os.sched_getaffinity(0))


def test_off_and_empty_mean_no_placement() -> None:
    assert parse_placement(None) is None
    assert parse_placement("") is None
    assert parse_placement(" Off ") is None


def test_auto_gives_the_controller_the_last_cpu_and_the_others_the_rest() -> None:
    placed = parse_placement("auto", FOUR)
    assert placed == Placement(controller=frozenset({3}), others=frozenset({0, 1, 2}))
    assert placed.cpus_of("controller") == {3}
    for name in ("recorder", "link_emulator", "plant"):
        assert placed.cpus_of(name) == {0, 1, 2}
    assert placed.cpus_of("nodes") == FOUR  # graph_nodes places its own threads
    assert placed.spec() == "3:0-2"
    assert parse_placement(placed.spec(), FOUR) == placed


def test_explicit_lists_and_default_others() -> None:
    assert parse_placement("1:0", FOUR) == Placement(frozenset({1}), frozenset({0}))
    assert parse_placement("2-3", FOUR) == Placement(frozenset({2, 3}), frozenset({0, 1}))
    assert parse_placement("0,2:1", FOUR) == Placement(frozenset({0, 2}), frozenset({1}))
    assert format_cpus([5, 0, 1, 2, 7, 8]) == "0-2,5,7-8"
    assert parse_cpus(format_cpus([5, 0, 1, 2, 7, 8]), range(10)) == {0, 1, 2, 5, 7, 8}


@pytest.mark.parametrize(
    ("spec", "available", "words"),
    [
        ("4:0", FOUR, "CPU 4 does not exist here"),
        ("1:7", FOUR, "CPU 7 does not exist here"),
        ("x", FOUR, "must be a CPU list"),
        ("1-", FOUR, "must be a CPU list"),
        ("3-1", FOUR, "is empty"),
        ("1:1", FOUR, "given to the controller and to the others"),
        ("0-3", FOUR, "no CPU left for the other nodes"),
        ("auto", frozenset({0}), "auto needs at least 2 CPUs"),
    ],
)
def test_bad_specs_name_the_field_and_what_is_allowed(
    spec: str, available: frozenset[int], words: str
) -> None:
    with pytest.raises(ConfigError, match=words) as caught:
        parse_placement(spec, available)
    assert str(caught.value).startswith("cpu_placement")
    if "exist" in words:
        assert "0-3" in str(caught.value)  # the CPUs there are


def test_orchestrate_refuses_a_cpu_that_does_not_exist(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = max(MINE) + 1
    code = orchestrate_main(["S2", "--output", str(tmp_path), "--cpu-placement", f"{missing}"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"CPU {missing} does not exist" in err, err
    assert "--cpu-placement" in err and not list(tmp_path.iterdir())


def _affinity_of(command_prefix: list[str]) -> list[int]:
    printed = subprocess.run(
        [
            *command_prefix,
            sys.executable,
            "-c",
            "import os; print(sorted(os.sched_getaffinity(0)))",
        ],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    ).stdout
    return [int(v) for v in printed.strip().strip("[]").split(",")]


def test_exec_prefix_runs_the_command_on_its_cpus() -> None:
    prefix = [sys.executable, "-m", "wifi_nmpc_bringup.graph.placement", str(MINE[-1]), "--"]
    assert _affinity_of(prefix) == [MINE[-1]]


def test_exec_prefix_refuses_a_bad_cpu_in_one_line() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "wifi_nmpc_bringup.graph.placement", "999", "--", "true"],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and "CPU 999 does not exist" in done.stderr


def test_a_started_process_runs_on_the_cpus_it_was_given(tmp_path: Path) -> None:
    log = tmp_path / "child.log"
    code = "import os; print(sorted(os.sched_getaffinity(0)))"
    child = start_process("child", [sys.executable, "-c", code], log_path=log, cpus={MINE[0]})
    child.popen.wait(timeout=60)
    stop_process(child)
    assert log.read_text().strip() == f"[{MINE[0]}]"


@pytest.mark.skipif(len(MINE) < 2, reason="needs 2 CPUs")
def test_graph_nodes_splits_threads_the_middleware_on_the_others(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    spec = f"{MINE[-1]}:{MINE[0]}"
    placed, rest = ros_one_process.placement_argument(
        ["graph_nodes", "--cpu-placement", spec, "--ros-args", "-p", "a:=1"]
    )
    assert placed == Placement(frozenset({MINE[-1]}), frozenset({MINE[0]}))
    assert rest == ["graph_nodes", "--ros-args", "-p", "a:=1"]
    assert ros_one_process.placement_argument(["graph_nodes", "--ros-args"]) == (
        None,
        ["graph_nodes", "--ros-args"],
    )
    pinned: list[frozenset[int]] = []
    monkeypatch.setattr(
        ros_one_process, "take_controller_cpus", lambda p: pinned.append(p.controller)
    )
    built: list[str] = []
    monkeypatch.setattr(
        ros_one_process, "NODES", (lambda: built.append("a"), lambda: built.append("b"))
    )
    for factory in ros_one_process.placed_nodes(placed):
        factory()
        assert pinned == ([] if built == ["a"] else [{MINE[-1]}])  # after the last node only
    assert built == ["a", "b"]
    assert ros_one_process.placed_nodes(None) == ros_one_process.NODES


def test_graph_nodes_refuses_a_bad_spec() -> None:
    with pytest.raises(ConfigError, match=r"graph_nodes\.--cpu-placement"):
        ros_one_process.placement_argument(["graph_nodes", "--cpu-placement", "999"])
    assert placement_module.main(["1"]) == 2  # usage


@pytest.mark.skipif(len(MINE) < 2, reason="needs 2 CPUs")
def test_split_threads_leaves_the_caller_on_the_controller_and_the_rest_on_the_others() -> None:
    import threading

    placed = Placement(frozenset({MINE[-1]}), frozenset({MINE[0]}))
    release = threading.Event()
    seen: dict[str, set[int]] = {}

    def worker(name: str) -> None:
        release.wait(30)
        seen[name] = os.sched_getaffinity(0)

    before = threading.Thread(target=worker, args=("before",))
    before.start()  # started before the block: moved to the others' at its end
    try:
        with placement_module.split_threads(placed):
            inside = threading.Thread(target=worker, args=("inside",))
            inside.start()  # inherits the others'
        assert os.sched_getaffinity(0) == {MINE[-1]}
    finally:
        release.set()
        before.join()
        inside.join()
        os.sched_setaffinity(0, set(MINE))
        placement_module.pin_other_threads(MINE)  # the test process's threads as they were
    assert seen == {"before": {MINE[0]}, "inside": {MINE[0]}}
