# Regime map of the stress suite (issue 10): where Wi-Fi timing starts to matter.
# Every stress controller (the wireless-aware one included: the cure belongs on the map)
# x TWT wake interval x station count, 16 rollouts per cell on the suite's seed (paired
# across controllers): 6 x 5 x 3 x 16 = 1440 rollouts of 250 steps.
# sweep --spec regime_map   (or a path); results/sweeps/regime_map by default
scenarios: [stress/baseline, stress/nmpc, stress/tube_paper, stress/tube_state, stress/delay_comp, stress/wireless_aware]
reference: stress/nmpc
rollouts: 16
grid:
  link.twt.wake_interval: [0.1, 0.13, 0.16, 0.19, 0.25]
  link.contention.n_stations: [8, 16, 32]
output: results/sweeps/regime_map
