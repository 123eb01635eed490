"""Fixtures shared by the whole suite.

Tests that start ROS 2 processes take ``ros_env`` (an environment with a
ROS_DOMAIN_ID no other test of this session uses) and ``processes`` (starts
processes in that environment and stops every one of them at teardown, with
SIGINT first, then escalation; ``processes.node`` starts an installed node).
``ros_probe.open(name)`` gives the test its own node and executor on the
test's domain, shut down at teardown.
"""

from __future__ import annotations

import importlib.util
import itertools
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
import yaml

from wifi_mpc_controller import codegen
from wifi_nmpc_bringup.config.scenario import load_scenario
from wifi_nmpc_common import cache
from wifi_nmpc_common.ament import confined_environment, find_executable
from wifi_nmpc_common.dds_domain import domain_sockets
from wifi_nmpc_common.processes import ManagedProcess, start_process, stop_process

REPO_ROOT = Path(__file__).resolve().parents[1]
# Fast DDS maps domain ids to UDP ports; ids up to 232 are valid on Linux.
_DOMAIN_LOW, _DOMAIN_HIGH = 1, 232


@pytest.fixture(scope="session", autouse=True)
def _private_stores(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """The table and calibration stores in a directory of this session, not the user's
    (the compiled ticks stay in the user's codegen cache: the same for every test)."""
    saved = {name: os.environ.get(name) for name in (cache.ROOT_ENV, codegen.CACHE_ENV)}
    os.environ[codegen.CACHE_ENV] = str(codegen.cache_directory())
    os.environ[cache.ROOT_ENV] = str(tmp_path_factory.mktemp("cache_root"))
    yield
    for name, value in saved.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository's top directory."""
    return REPO_ROOT


@pytest.fixture(scope="session")
def _domain_ids() -> Iterator[int]:
    # Start at a pid-dependent offset so two pytest runs on one machine rarely collide.
    span = _DOMAIN_HIGH - _DOMAIN_LOW + 1
    start = os.getpid() % span
    return (_DOMAIN_LOW + (start + i) % span for i in itertools.count())


@pytest.fixture
def ros_domain_id(_domain_ids: Iterator[int]) -> int:
    """A ROS_DOMAIN_ID of this test alone (skipping domains others use right now)."""
    for _ in range(_DOMAIN_HIGH):
        domain = next(_domain_ids)
        if not domain_sockets(domain):
            return domain
    pytest.fail("no free ROS domain on this machine")


@pytest.fixture
def ros_env(ros_domain_id: int) -> dict[str, str]:
    """The process environment with this test's ROS_DOMAIN_ID, DDS confined to loopback."""
    if not os.environ.get("AMENT_PREFIX_PATH"):
        pytest.fail(
            "AMENT_PREFIX_PATH is not set: run the tests through `make test` "
            "(or `source env.sh` first)"
        )
    env = confined_environment(dict(os.environ))
    env["ROS_DOMAIN_ID"] = str(ros_domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class ProcessPool:
    """Starts processes for one test and stops all of them at its end."""

    def __init__(self, env: Mapping[str, str], log_dir: Path) -> None:
        self.env = dict(env)
        self.log_dir = log_dir
        self.started: list[ManagedProcess] = []

    def start(self, name: str, command: Sequence[str], **extra_env: str) -> ManagedProcess:
        """Start ``command`` with the test's environment (plus ``extra_env``)."""
        env = {**self.env, **extra_env}
        process = start_process(name, command, env=env, log_path=self.log_dir / f"{name}.log")
        self.started.append(process)
        return process

    def node(
        self, name: str, package: str, executable: str, *ros_args: str, **parameters: float | str
    ) -> ManagedProcess:
        """Start the installed node ``package``/``executable``.

        ``--ros-args`` then ``ros_args`` (e.g. ``-r``, ``/a:=/b``), then ``-p name:=value``
        for each of ``parameters``.
        """
        args = [*ros_args]
        for key, value in parameters.items():
            args += ["-p", f"{key}:={value}"]
        command = [str(find_executable(package, executable))]
        return self.start(name, [*command, "--ros-args", *args] if args else command)

    def python(self, name: str, *args: str) -> ManagedProcess:
        """Start the venv's Python with ``args``."""
        return self.start(name, [sys.executable, *args])

    def stop_all(self) -> None:
        """Stop every process started by this pool (SIGINT, then escalation)."""
        for process in reversed(self.started):
            stop_process(process)


@pytest.fixture
def processes(ros_env: dict[str, str], tmp_path: Path) -> Iterator[ProcessPool]:
    """A :class:`ProcessPool` in this test's ROS domain, cleaned up at teardown."""
    pool = ProcessPool(ros_env, tmp_path / "process_logs")
    try:
        yield pool
    finally:
        pool.stop_all()


class RosProbe:
    """The test's own nodes, each in its own context with an executor, on the test's domain."""

    def __init__(self, domain_id: int) -> None:
        self.domain_id = domain_id
        self._opened: list[tuple[Any, Any]] = []  # (context, node)

    def open(self, name: str) -> tuple[Any, Any]:
        """A new node ``name`` and a ``SingleThreadedExecutor`` holding it."""
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        context = Context()
        rclpy.init(context=context, domain_id=self.domain_id)
        try:
            node = Node(name, context=context)
        except BaseException:
            rclpy.try_shutdown(context=context)
            raise
        self._opened.append((context, node))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        return node, executor

    def close(self) -> None:
        """Destroy the nodes and shut their contexts down."""
        import rclpy

        while self._opened:
            context, node = self._opened.pop()
            try:
                node.destroy_node()
            finally:
                rclpy.try_shutdown(context=context)


@pytest.fixture
def ros_probe(ros_domain_id: int) -> Iterator[RosProbe]:
    """A :class:`RosProbe` on this test's ROS domain, shut down at teardown."""
    probe = RosProbe(ros_domain_id)
    try:
        yield probe
    finally:
        probe.close()


ScriptLoader = Callable[[str], ModuleType]


@pytest.fixture(scope="session")
def load_script() -> ScriptLoader:
    """A loader of ``scripts/<name>.py`` as a module (scripts/ on ``sys.path`` for the
    scripts that import a sibling; registered in ``sys.modules``, where dataclasses look
    their module up)."""
    scripts = Path(__file__).resolve().parents[1] / "scripts"

    def load(name: str) -> ModuleType:
        if name in sys.modules:
            return sys.modules[name]
        if str(scripts) not in sys.path:
            sys.path.insert(0, str(scripts))
        spec = importlib.util.spec_from_file_location(name, scripts / f"{name}.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        return module

    return load


WaitFor = Callable[[Callable[[], object], float, str], None]


@pytest.fixture(scope="session")
def wait_for() -> WaitFor:
    """``wait_for(predicate, timeout, what)``: poll ``predicate`` every 50 ms until it is
    true; AssertionError naming ``what`` after ``timeout`` [s]."""

    def wait(predicate: Callable[[], object], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}")
            time.sleep(0.05)

    return wait


@pytest.fixture
def crossing_stress_file(tmp_path: Path) -> Path:
    """``stress/nmpc`` with its first moving disc crossing the reference where the robot
    is at t ~ 2.5 s (x ~ 0.3 m): the robot's disc enters it in three episodes, up to 62 mm
    deep (batch loop, seed 10). Written to this test's ``tmp_path``."""
    data = load_scenario("stress/nmpc").to_dict()
    data["world"]["moving_obstacles"][0] = {
        "radius": 0.1,
        "start": [0.30, -0.85],
        "velocity": [0.0, 0.3],
    }
    path = tmp_path / "stress_crossing.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


ColconBuild = Callable[..., Path]


@pytest.fixture(scope="session")
def colcon_build() -> ColconBuild:
    """``colcon_build(workspace, base, *options, timeout=...)``: ``colcon build`` of
    ``workspace`` with its log, build and install bases under ``base`` and the extra
    ``options`` (e.g. ``--merge-install``); asserts success and returns the install base."""

    def build(workspace: Path, base: Path, *options: str, timeout: float = 900.0) -> Path:
        colcon = shutil.which("colcon", path=str(Path(sys.executable).parent))
        assert colcon is not None, "colcon is not installed in the venv"
        command = [colcon, "--log-base", str(base / "log"), "build", *options]
        command += ["--build-base", str(base / "build"), "--install-base", str(base / "install")]
        command += ["--event-handlers", "console_direct-"]
        result = subprocess.run(
            command, cwd=workspace, capture_output=True, text=True, check=False, timeout=timeout
        )
        assert result.returncode == 0, result.stdout + result.stderr
        return base / "install"

    return build


LinkCounters = Callable[[str], tuple[int, ...]]


@pytest.fixture(scope="session")
def cmd_link_counters() -> LinkCounters:
    """``cmd_link_counters(log)``: the command flow's exit counters from a link emulator's
    log (``DelayLine.summary``'s line, with no packet sent before the first arrival):
    (in, delivered, dropped, model, queue_cap, input_overflow, in flight at exit)."""
    pattern = re.compile(
        r"cmd: (\d+) in = (\d+) delivered \+ (\d+) dropped \((\d+) model, (\d+) queue_cap, "
        r"(\d+) input_overflow\) \+ (\d+) in flight at exit; 0 sent before the first arrival"
    )

    def counters(log: str) -> tuple[int, ...]:
        found = pattern.search(log)
        assert found is not None, log
        return tuple(map(int, found.groups()))

    return counters
