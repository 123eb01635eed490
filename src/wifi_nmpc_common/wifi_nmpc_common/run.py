"""The run figures a scenario gives every component: its seed and control period (pure).

Section ``run`` of a node's configuration file; the scenario's top-level
``seed`` and ``dt`` keys are validated by the same class, so the range and the
default of each live here once.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wifi_nmpc_common.validation import reject_unknown_keys, require_int, require_positive

DEFAULT_DT = 0.1  # [s] the control period h of the paper (section VI-A)
SEED_MAX = 2**32 - 1


def _dotted(field: str, key: str) -> str:
    return f"{field}.{key}" if field else key


@dataclass(frozen=True)
class RunConfig:
    """The seed and control period of a run.

    Attributes:
        seed: [-] integer in [0, 2^32 - 1]; every random draw flows from it.
        dt: [s] control period h, in (0, inf).
    """

    seed: int = 0
    dt: float = DEFAULT_DT

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], field: str = "run") -> RunConfig:
        """Validate ``data`` (keys ``seed``, ``dt``); unknown keys are rejected."""
        reject_unknown_keys(field, data, [f.name for f in dataclasses.fields(cls)])
        defaults = cls()
        return cls(
            seed=require_int(
                _dotted(field, "seed"), data.get("seed", defaults.seed), low=0, high=SEED_MAX
            ),
            dt=require_positive(_dotted(field, "dt"), data.get("dt", defaults.dt)),
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping that :meth:`from_dict` reads back."""
        return dataclasses.asdict(self)
