# The stress suite (issue 10): every controller file in this folder x the link regimes below.
# Controllers: each stress/<controller>.yaml except the baseline (add a controller by adding
# its file, e.g. stress/wireless_aware.yaml for issue 11). All files share seed 10, so rollout
# r of every cell saw the same TWT phase, link/odometry/perception streams, noise and obstacles:
# the comparisons are paired. Regimes are dotted overrides of the files' keys.
name: stress
baseline: baseline   # standard NMPC over an ideal link (commands, odometry, perception instant)
reference: nmpc      # paired differences against the baseline and against this
rollouts: 16
regimes:
- {name: 8sta_190ms, overrides: {link.contention.n_stations: 8, link.twt.wake_interval: 0.19}}
- {name: 8sta_100ms, overrides: {link.contention.n_stations: 8, link.twt.wake_interval: 0.1}}
- {name: 32sta_190ms, overrides: {link.contention.n_stations: 32, link.twt.wake_interval: 0.19}}
- {name: 32sta_100ms, overrides: {link.contention.n_stations: 32, link.twt.wake_interval: 0.1}}
