"""Sorted access-delay tables, drawn at a quantile (the samplers' fast path)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class DelayTable:
    """Sorted access-delay samples of one (contenders, channel state) case.

    Access tables (:meth:`ContentionModel.access_table`) also carry the
    sender's view and the contenders; ``table(k)`` fills them from ``service``.
    """

    service: NDArray[np.float64]
    """Ascending; dropped frames last [s]. Access tables: to the end of the data PPDU."""
    dropped: NDArray[np.bool_]
    attempts: NDArray[np.int64]
    sender: NDArray[np.float64] | None = None
    """To the end of the ACK (dropped: of the last attempt) [s]; None: ``service``."""
    contenders: NDArray[np.int64] | None = None
    """Stations with a frame queued when the frame arrived, itself included."""

    def lookup_access(
        self, u: NDArray[np.float64]
    ) -> tuple[
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.int64],
        NDArray[np.int64],
    ]:
        """(service, sender, dropped, attempts, contenders) at quantiles ``u`` in [0, 1)."""
        idx = (u * self.service.size).astype(np.int64)
        np.minimum(idx, self.service.size - 1, out=idx)
        sender = self.service if self.sender is None else self.sender
        contenders = np.ones_like(self.attempts) if self.contenders is None else self.contenders
        return (
            self.service[idx],
            sender[idx],
            self.dropped[idx],
            self.attempts[idx],
            contenders[idx],
        )

    def at_access(self, u: float) -> tuple[float, float, bool, int, int]:
        """One :meth:`lookup_access` sample (the scheduler's per-packet path)."""
        i = min(int(u * self.service.size), self.service.size - 1)
        sender = self.service if self.sender is None else self.sender
        contenders = 1 if self.contenders is None else int(self.contenders[i])
        return (
            float(self.service[i]),
            float(sender[i]),
            bool(self.dropped[i]),
            int(self.attempts[i]),
            contenders,
        )

    def lookup(
        self, u: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.int64]]:
        """Samples at quantiles ``u`` in [0, 1)."""
        idx = np.minimum((u * self.service.size).astype(np.int64), self.service.size - 1)
        return self.service[idx], self.dropped[idx], self.attempts[idx]

    def at(self, u: float) -> tuple[float, bool, int]:
        """One sample at quantile ``u`` in [0, 1) (the scheduler's per-packet path)."""
        i = min(int(u * self.service.size), self.service.size - 1)
        return float(self.service[i]), bool(self.dropped[i]), int(self.attempts[i])
