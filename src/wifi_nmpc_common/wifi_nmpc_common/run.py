"""The run figures a scenario gives every component: its seed and control period (pure).

Section ``run`` of a node's configuration file; the scenario's top-level
``seed`` and ``dt`` keys are validated by the same class, so the range and the
default of each live here once.
"""

from __future__ import annotations

from dataclasses import dataclass

from wifi_nmpc_common.schema import Section, setting

DEFAULT_DT = 0.1  # [s] the control period h of the paper (section VI-A)
SEED_MAX = 2**32 - 1


@dataclass(frozen=True)
class RunConfig(Section):
    """The seed and control period of a run."""

    FIELD = "run"

    seed: int = setting(0, "every random draw flows from it", low=0, high=SEED_MAX)
    dt: float = setting(DEFAULT_DT, "control period h", "s", low=0.0, low_open=True)
