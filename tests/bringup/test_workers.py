"""Worker pool: job choice prefers the controller a worker already built."""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import pytest

from wifi_nmpc_bringup.batch.jobs import JobKind, PrepareJob, RolloutJob, Tag
from wifi_nmpc_bringup.batch.workers import WorkerPool
from wifi_nmpc_bringup.config.scenario import load_scenario


def _python_output(code: str) -> str:
    """What ``code`` prints, run in a fresh interpreter (limits must not leak into this one)."""
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    ).stdout


def _rollout(scenario: dict[str, Any], index: int) -> tuple[Tag, RolloutJob]:
    return (Tag(JobKind.ROLLOUT, index), RolloutJob(scenario, index))


def test_pick_prefers_preparations_then_own_then_fresh_controllers() -> None:
    # three OCP structures (the tube's margins alone would not make another build)
    standard = {"controller": {"variant": "nmpc"}, "world": {}}
    tube = {"controller": {"variant": "tube", "horizon": 12}, "world": {}}
    dense = {"controller": {"variant": "tube", "horizon": 15}, "world": {}}
    with WorkerPool(0) as pool:
        key = pool._controller_key
        standard_key = key(RolloutJob(standard, 0))
        tube_key = key(RolloutJob(tube, 0))
        dense_key = key(_rollout(dense, 2)[1])
        assert standard_key is not None and tube_key is not None and dense_key is not None
        assert key(PrepareJob(standard)) is None
        pool._queue = [_rollout(standard, 0), _rollout(tube, 1), _rollout(dense, 2)]
        assert pool._pick(set(), set()) == 0  # nothing built anywhere: the first
        assert pool._pick({tube_key}, {standard_key}) == 1  # its own controller
        assert pool._pick(set(), {standard_key, tube_key}) == 2  # one nobody built
        # every controller built elsewhere: the first (balance beats builds)
        assert pool._pick(set(), {standard_key, tube_key, dense_key}) == 0
        pool._queue.append((Tag(JobKind.PREPARE, 3), PrepareJob(standard)))
        assert pool._pick({standard_key}, set()) == 3  # preparations go first


def test_single_threaded_blas_keeps_the_results_and_restores_the_count() -> None:
    # in a child process: the limit must not leak into the test process
    code = (
        "import numpy as np\n"
        "from wifi6_link_emulator.channel import effective_snr_db\n"
        "from wifi_nmpc_bringup.batch.workers import _thread_calls, openblas_paths, "
        "single_threaded_blas\n"
        "counts = lambda: [int(get()) for _, get in _thread_calls(openblas_paths())]\n"
        "a = effective_snr_db(19.8, 50.0, 20, 500, np.random.default_rng(1), 2)\n"
        "before = counts()\n"
        "with single_threaded_blas() as limited:\n"
        "    inside = counts()\n"
        "    b = effective_snr_db(19.8, 50.0, 20, 500, np.random.default_rng(1), 2)\n"
        "print(limited, bool(np.array_equal(a, b)), set(inside) <= {1}, counts() == before)\n"
    )
    limited, same, one_thread, restored = _python_output(code).split()
    assert same == "True" and one_thread == "True" and restored == "True"
    if sys.platform.startswith("linux"):
        assert int(limited) >= 1  # numpy's OpenBLAS at least


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/task")
def test_a_worker_forked_under_the_limit_starts_no_blas_threads() -> None:
    # the channel model's matrix product in a forked child: no thread besides its own
    code = (
        "import multiprocessing, os\n"
        "import numpy as np\n"
        "from wifi6_link_emulator.channel import effective_snr_db\n"
        "from wifi_nmpc_bringup.batch.workers import single_threaded_blas\n"
        "def child(pipe):\n"
        "    effective_snr_db(19.8, 50.0, 20, 500, np.random.default_rng(1), 2)\n"
        "    pipe.send(len(os.listdir('/proc/self/task')))\n"
        "with single_threaded_blas():\n"
        "    parent_end, child_end = multiprocessing.Pipe()\n"
        "    process = multiprocessing.get_context('fork').Process(target=child, "
        "args=(child_end,))\n"
        "    process.start()\n"
        "    print(parent_end.recv())\n"
        "    process.join()\n"
    )
    assert int(_python_output(code)) == 1


def test_pool_answers_every_job_once_with_jobs_waiting_in_the_pipes() -> None:
    # more jobs than workers (each worker holds two), and jobs pushed while running
    ideal = load_scenario("S1").replace(steps=5).to_dict()
    jobs = [(Tag(JobKind.PREPARE, index), PrepareJob(ideal)) for index in range(7)]
    answered: list[Tag] = []
    with WorkerPool(2) as pool:
        for tag, payload in pool.run(jobs):
            answered.append(tag)
            assert payload.scenario["name"] == "S1"
            if tag == Tag(JobKind.PREPARE, 0):
                for index in range(7, 10):
                    pool.push(Tag(JobKind.PREPARE, index), PrepareJob(ideal))
    assert sorted(t.index for t in answered) == list(range(10))
    assert {t.kind for t in answered} == {JobKind.PREPARE}


def test_schedule_prepares_first_then_queues_each_scenarios_rollouts() -> None:
    from wifi_nmpc_bringup.batch.jobs import Prepared, Schedule

    ideal = load_scenario("S1").replace(rollouts=2, steps=5)
    linked = load_scenario("S2").replace(rollouts=3, steps=5)
    schedule = Schedule([linked, ideal])
    first = schedule.first_jobs()
    assert [tag for tag, _ in first] == [
        Tag(JobKind.PREPARE, 0),
        Tag(JobKind.ROLLOUT, 1),
        Tag(JobKind.ROLLOUT, 1),
    ]
    assert [job.rollout for _, job in first[1:]] == [0, 1]  # type: ignore[union-attr]
    ready = Prepared(linked.to_dict(), None, 0.5, link=("a", "b", "c"))  # type: ignore[arg-type]
    rollouts = schedule.take(Tag(JobKind.PREPARE, 0), ready)
    assert [job.link for _, job in rollouts] == ["a", "b", "c"]  # type: ignore[union-attr]
    assert schedule.prepare_time == 0.5
