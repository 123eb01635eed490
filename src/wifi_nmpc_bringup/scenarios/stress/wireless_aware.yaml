# Stress suite, controller: wireless-aware NMPC (issue 11: packetized plan, TWT-aware effect
# time, slew limits, residual tube), calibrated from the link
# What it stresses (issue 10, docs/experiments.md#stress-suite): a fast reference (peak
# 0.754 m/s = 94 % of v_max: a = 1.5 m, period 12.5 s, two laps), Gilbert-Elliott bursts
# (good->bad 0.02, bad->good 0.128 per packet, 10 dB SNR drop in the bad state), process
# noise (0.02 m/sqrt(s), 0.02 rad/sqrt(s)) and odometry noise (1 cm, 0.01 rad), odometry
# over its own uplink flow at 20 Hz (graph.link_odom), two discs crossing the path whose
# state reaches the controller over the link (world.perception_link), and the TWT phase
# drawn per rollout from the seed (link.twt.phase: random). Base link: 8 STAs, TWT 190 ms;
# the suite (stress/suite.yaml) also runs 32 STAs and TWT 100 ms by dotted overrides.
# Every controller file of the suite has seed 10: the same draws, so comparisons are
# paired. This file is nmpc.yaml with the controller section of S3w (wireless-aware,
# detour margin 0.05 as there); the TWT phase the controller's timing uses is each
# rollout's own (calibration.rollout_controller), its odometry is predicted forward
# from its stamp through the plans sent.
# Units: times [s], lengths [m], angles [rad], speeds [m/s], [rad/s]; link times in
# seconds, fields named *_us / *_ns / *_db / *_mhz say so. Keys: docs/experiments.md.
name: stress_wireless_aware
description: 'Stress suite: wireless-aware NMPC (packetized, TWT-aware, slew-limited, residual tube), calibrated from the link'
seed: 10
steps: 250
dt: 0.1
rollouts: 16
link:
  enabled: true
  phy:
    mcs: 7
    bandwidth_mhz: 20
    guard_interval_us: 0.8
    he_ltf: 2
    coding: bcc
    spatial_streams: 1
    payload_bytes: 200
    mac_header_bytes: 26
    ack: ack
    ack_rate_mbps: 24.0
    carrier_frequency_ghz: 5.2
  contention:
    n_stations: 8
    access_category: custom
    cw_min: 16
    cw_max: 128
    aifsn: 2
    retry_limit: 7
    other_traffic: periodic
    other_load_hz: 10.0
  channel:
    snr_db: 20.0
    per_model: model_d_esm
    delay_spread_ns: 50.0
    channel_realisations: 2000
    rx_antennas: 2
    phase_noise_deg: 1.0
    cfo_ppm: 10.0
    cfo_residual: 0.01
    iq_amplitude_db: 0.1
    iq_phase_deg: 0.0
    agc_settling_us: 3.0
  twt:
    enabled: true
    wake_interval: 0.19
    wake_duration: 0.005
    phase: random  # drawn per rollout from the seed
  traffic:
    control_period: 0.1
    compute_time: 0.002
    compute_jitter: 0.0
  burst:
    model: gilbert_elliott
    p: 0.128
    p_good_to_bad: 0.02
    p_bad_to_good: 0.128
    bad_snr_drop_db: 10.0
controller:
  variant: wireless_aware
  horizon: 7  # 7 stages: the hold stage, then 6 of 3 slots (plan_step): a 1.9 s plan (19 slots)
  dt: 0.1
  Q: [[10.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 0.0, 1.0]]
  R: [[1.0, 0.0], [0.0, 0.5]]
  Q_terminal: null
  v_max: 0.8
  omega_max: 2.0
  backend: rti
  integrator: rk4
  input_cost: deviation
  nominal_delay: 0.0
  tau_max: 0.0
  delta_p99: 0.0
  tightening: quantile  # conformal: the measured one-step prediction error (calibration rollouts)
  # wireless-aware: the whole plan goes to the plant's plan buffer; its effect time is
  # predicted from the TWT schedule (timing: filled by calibrate); |u_k - u_k-1| limited
  packetized: true
  tube: true
  delay_prediction: twt
  playback: acknowledged  # the robot's reports of the plans it received (with its odometry)
  slew_limit: null  # on the ideal link the S3 limits cost +0.11 m RMSE (ablation)
  plan_step: 3  # chosen on design seed 11 from N = 20 x 1, 10 x 2, 11 x 2, 7 x 3 (docs/experiments.md)
  coverage: 0.7  # chosen on design seed 11 from {0.5, 0.7, 0.85, 0.95}
  residual_position: 0.0
  residual_heading: 0.0
  # near-hard obstacle constraints (exact penalty); the deadlock in front of the on-path
  # obstacles is removed by the reference detour (docs/controller.md)
  obstacle_slack_weight: 1000.0
  clearance_buffer: 0.005
  max_iterations: 200
  rti_qp_solver: daqp
  rti_iterations: 1
  rti_step_tolerance: 1.0e-10
  stall_speed: 0.05
  reference_detour: true
  detour_margin: 0.05  # the plan acts from its effect time: start the detour earlier (N = 10 parks at 0.03)
  calibrate: true
plant:
  command_timeout: 0.5
  plan_timeout: run_out  # a plan is played until it runs out (N h); command_timeout: single Twists (docs/experiments.md)
  initial_state: null
  initial_offset: [0.0, 0.0, 0.0]
  process_noise_density: [0.02, 0.02, 0.02]  # [m/sqrt(s), m/sqrt(s), rad/sqrt(s)]
  odometry_noise_std: [0.01, 0.01, 0.01]  # [m, m, rad]
world:
  robot_radius: 0.1  # paper silent: our choice
  reference:
    type: lemniscate
    a: 1.5
    period: 12.5  # peak speed 0.754 m/s
    phase: 0.0
  obstacles:  # on the path: the crossing, right lobe at s = pi/4, left lobe at s = 3 pi/4
  - {x: 0.0, y: 0.0, radius: 0.15}
  - {x: 0.7071067811865476, y: 0.5, radius: 0.15}
  - {x: -0.7071067811865476, y: -0.5, radius: 0.15}
  moving_obstacles:  # crossing the path (centres [m], velocities [m/s])
  - {radius: 0.12, start: [0.6, -1.3], velocity: [0.0, 0.18]}   # crosses the right lobe upwards
  - {radius: 0.12, waypoints: [[-1.3, 0.45], [1.3, -0.45]], speed: 0.22, loop: true}  # sweeps the crossing
  perception_link: true  # their state reaches the controller over the link (flow "obstacles")
batch:
  # send offset after each tick [s] (fixed: bit-for-bit reproducible; 'measured': solve time)
  compute_time: 0.002
  calibration_packets: 2000
  lap_tolerance: 0.5
  residual_rollouts: 4  # calibration rollouts of the quantile tube (indices 1 000 000 + i)
graph:
  link_odom: true   # odometry over its own link flow (also in the batch loop)
  odom_rate: 20.0   # [Hz] (the graph default is 50 Hz; 20 Hz: a robot reporting over Wi-Fi)
