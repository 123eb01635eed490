"""Burst correlation of consecutive packets: Geometric(p), Gilbert-Elliott, an estimator of p.

* Geometric(p) (the paper's Assumption 1): the trace is a sequence of bursts whose
  lengths are Geometric(p) on {1, 2, ...} (mean 1/p); the packets of one burst
  share one draw of the channel/contention quantile ``u`` (so they see
  correlated delays), bursts are independent. The marginal law is unchanged
  and the autocorrelation at lag j is exactly ``(1 - p)^j``.
* Gilbert-Elliott: a two-state Markov channel (good/bad) with per-packet
  transition probabilities; the bad state lowers the SNR.
* :func:`estimate_burst_p`: ``p = 1 - rho_1`` from a trace's lag-1 autocorrelation.

Each model has a vectorised ``sample(n)`` and a stateful ``step()`` (the
event-driven scheduler's per-packet call); both continue the same process.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wifi6_link_emulator.config import BurstConfig


class GeometricBurst:
    """Quantile process of the Geometric(p) burst model."""

    def __init__(self, p: float, rng: np.random.Generator) -> None:
        self.p = p
        self._rng = rng
        self._u = float(rng.random())

    def sample(self, n: int) -> NDArray[np.float64]:
        """Quantiles of the next ``n`` packets."""
        if n == 0:
            return np.zeros(0)
        # the first packet continues the current burst with probability 1 - p
        lengths: list[NDArray[np.int64]] = []
        total = 0
        while total < n:
            chunk = self._rng.geometric(
                self.p, size=max(16, math.ceil((n - total) * self.p * 1.2) + 8)
            )
            lengths.append(chunk)
            total += int(chunk.sum())
        runs = np.concatenate(lengths)
        values = self._rng.random(runs.size)
        if self._rng.random() >= self.p:
            values[0] = self._u
        u = np.repeat(values, runs)[:n]
        # memoryless: whether the last burst goes on is decided at the next call
        self._u = float(u[-1])
        return u

    def step(self, uniform: Callable[[], float] | None = None) -> float:
        """Quantile of the next packet (uniforms from ``uniform``, else the generator)."""
        draw = uniform if uniform is not None else self._rng.random
        if draw() < self.p:
            self._u = float(draw())
        return self._u


class GilbertElliott:
    """Two-state Markov channel: 0 good, 1 bad."""

    def __init__(
        self, p_good_to_bad: float, p_bad_to_good: float, rng: np.random.Generator
    ) -> None:
        self.p_gb = p_good_to_bad
        self.p_bg = p_bad_to_good
        self._rng = rng
        self._state = int(rng.random() < self.stationary_bad)

    @property
    def stationary_bad(self) -> float:
        """Stationary probability of the bad state."""
        return self.p_gb / (self.p_gb + self.p_bg)

    def sample(self, n: int) -> NDArray[np.int64]:
        """States of the next ``n`` packets (alternating Geometric sojourns)."""
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        first = self.step()
        leave = (self.p_gb, self.p_bg)
        chunks: list[NDArray[np.int64]] = []
        total = 0
        while total < n:
            pairs = max(8, math.ceil((n - total) / (1.0 / self.p_gb + 1.0 / self.p_bg)) + 4)
            own = self._rng.geometric(leave[first], size=pairs)
            other = self._rng.geometric(leave[1 - first], size=pairs)
            lengths = np.empty(2 * pairs, dtype=np.int64)
            lengths[0::2], lengths[1::2] = own, other
            chunks.append(lengths)
            total += int(lengths.sum())
        lengths = np.concatenate(chunks)
        values = (first + np.arange(lengths.size)) % 2
        states = np.repeat(values, lengths)[:n].astype(np.int64)
        # Markov: the state of the last packet is all the next call needs
        self._state = int(states[-1])
        return states

    def step(self, uniform: Callable[[], float] | None = None) -> int:
        """State of the next packet (uniforms from ``uniform``, else the generator)."""
        leave = self.p_gb if self._state == 0 else self.p_bg
        draw = uniform if uniform is not None else self._rng.random
        if draw() < leave:
            self._state = 1 - self._state
        return self._state


def lag1_autocorrelation(trace: ArrayLike) -> float:
    """Sample lag-1 autocorrelation of a trace (NaN entries dropped)."""
    x = np.asarray(trace, dtype=np.float64)
    x = x[~np.isnan(x)]
    if x.size < 3:
        raise ValueError("need at least 3 values for an autocorrelation")
    d = x - x.mean()
    denom = float(np.dot(d, d))
    if denom == 0.0:
        return 1.0
    return float(np.dot(d[:-1], d[1:]) / denom)


def estimate_burst_p(trace: ArrayLike) -> float:
    """Geometric(p) burst parameter from a trace: p = 1 - rho_1, clipped to (0, 1]."""
    rho = lag1_autocorrelation(trace)
    return float(min(1.0, max(1e-6, 1.0 - rho)))


class BurstProcess:
    """The configured burst model: per-packet quantiles ``u`` and channel states."""

    def __init__(self, config: BurstConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._geometric = GeometricBurst(config.p, rng) if config.model == "geometric" else None
        self._ge = (
            GilbertElliott(config.p_good_to_bad, config.p_bad_to_good, rng)
            if config.model == "gilbert_elliott"
            else None
        )

    def sample(self, n: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """(quantiles, states) of the next ``n`` packets."""
        u = self._geometric.sample(n) if self._geometric else self._rng.random(n)
        states = self._ge.sample(n) if self._ge else np.zeros(n, dtype=np.int64)
        return u, states

    def step(self, uniform: Callable[[], float] | None = None) -> tuple[float, int]:
        """(quantile, state) of the next packet.

        ``uniform``: source of uniforms on [0, 1) (the scheduler's
        :class:`~.draws.UniformBlocks`); None draws from the generator.
        """
        if self._geometric:
            u = self._geometric.step(uniform)
        else:
            u = uniform() if uniform is not None else float(self._rng.random())
        state = self._ge.step(uniform) if self._ge else 0
        return u, state

    def steps(self, count: int, uniform: Callable[[], float]) -> list[tuple[float, int]]:
        """``count`` calls of :meth:`step` with ``uniform``: the same draws in the same order,
        the Gilbert-Elliott chain run on local floats (the scheduler's whole-flow path)."""
        ge = self._ge
        if self._geometric is not None or ge is None:
            return [self.step(uniform) for _ in range(count)]
        state, leave_good, leave_bad = ge._state, ge.p_gb, ge.p_bg
        out = []
        for _ in range(count):
            u = uniform()
            if uniform() < (leave_good if state == 0 else leave_bad):
                state = 1 - state
            out.append((u, state))
        ge._state = state
        return out
