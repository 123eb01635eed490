"""scripts/ns3_service.py: the queue split, the FIFO it rebuilds and the attempt trace reader."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def test_split_queue_recovers_the_fifo_it_came_from(
    load_script: Callable[[str], ModuleType],
) -> None:
    script = load_script("ns3_service")
    rng = np.random.default_rng(3)
    arrival = np.cumsum(rng.uniform(0.0, 0.02, 400))
    service = rng.exponential(0.01, 400)
    ack = 44e-6
    delay = script.fifo_delays(arrival, service, ack)
    wait, recovered = script.split_queue(arrival, delay, ack)
    assert np.mean(wait > 1e-9) > 0.2  # the test queues often
    np.testing.assert_allclose(recovered, service, atol=1e-12)
    np.testing.assert_allclose(wait + recovered, delay, atol=1e-12)


def test_hand_worked_fifo(load_script: Callable[[str], ModuleType]) -> None:
    script = load_script("ns3_service")
    # second frame arrives 1 ms into the first one's 5 ms service: waits 4 ms + ACK
    delay = script.fifo_delays(np.array([0.0, 0.001]), np.array([0.005, 0.002]), 0.0001)
    np.testing.assert_allclose(delay, [0.005, 0.004 + 0.0001 + 0.002])


def test_autocorrelation_of_an_alternating_sequence(
    load_script: Callable[[str], ModuleType],
) -> None:
    script = load_script("ns3_service")
    rho = script.autocorrelation(np.tile([1.0, -1.0], 50), (1, 2))
    assert rho[0] == pytest.approx(-0.99)
    assert rho[1] == pytest.approx(0.98)


def test_attempt_trace_counts_a_doubly_reported_drop_once(
    tmp_path: Path, load_script: Callable[[str], ModuleType]
) -> None:
    script = load_script("ns3_service")
    trace = tmp_path / "x_service.txt"
    lines = ["1.0 0 T", "1.1 0 A", "2.0 3 T", "2.1 3 T", "2.2 3 D", "2.2 3 D", "3.0 0 T"]
    trace.write_text("\n".join(lines) + "\n")
    frames = script.attempts_per_frame(trace)
    np.testing.assert_array_equal(frames[0], [[1.1, 1.0]])  # the last attempt is unfinished
    np.testing.assert_array_equal(frames[3], [[2.2, 2.0]])
