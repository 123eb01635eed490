"""The paper's figures the experiments are set beside, labelled as the paper's (pure).

Table I (latency statistics of the two closing-note configurations) feeds the
``design`` report; Table II (violation rate, RMSE, P99 solver time of S1 .. S4d)
is printed next to the produced table and drawn into Fig. 3.
"""

from __future__ import annotations

# Table I of the paper (mean, P99, P99_dev in ms): the two configurations of the
# closing note. These are the paper's numbers, labelled as such in the report.
PAPER_CONFIGURATIONS: tuple[tuple[str, int, float, float, float, float], ...] = (
    ("paper Table I: 8 STAs, SP = 100 ms", 8, 0.100, 2.14e-3, 3.03e-3, 1.92e-3),
    ("paper Table I: 32 STAs, SP = 190 ms", 32, 0.190, 93.63e-3, 184.5e-3, 91.97e-3),
)
PAPER_BURST_P = 0.128

PAPER_TABLE_II: dict[str, dict[str, float]] = {
    # The paper's Table II (violation rate [-], RMSE [m], P99 solver time [s]).
    "S1": {"violation_rate": 0.151, "rmse": 0.138, "solver_p99": 0.0527},
    "S2": {"violation_rate": 0.151, "rmse": 0.138, "solver_p99": 0.0527},
    "S3": {"violation_rate": 0.148, "violation_std": 0.005, "rmse": 0.138, "solver_p99": 0.0650},
    "S4": {"violation_rate": 0.111, "violation_std": 0.008, "rmse": 0.191, "solver_p99": 0.0572},
    "S4d": {"violation_rate": 0.115, "violation_std": 0.003, "rmse": 0.189, "solver_p99": 0.0572},
}
