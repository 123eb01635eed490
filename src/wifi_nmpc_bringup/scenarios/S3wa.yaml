# Scenario S3wa: Beyond the paper: the wireless-aware NMPC as configured for the stress suite
# (stress/wireless_aware.yaml's controller section: N = 7 stages at plan_step 3, a 1.9 s plan;
# no slew limit, the robot's plan reports, quantile tube at coverage 0.7), 8 STAs, TWT-worst
# SP = 190 ms (S3's link)
# Every parameter of the condition, explicit (the loader validates each section with its
# package's config and rejects unknown keys). Units: times [s], lengths [m], angles [rad],
# speeds [m/s], [rad/s]; link times in seconds, fields named *_us / *_ns / *_db / *_mhz say so.
# Keys, ranges and the choices behind the values: docs/experiments.md.
#   link: wifi6_link_emulator LinkConfig (enabled: false = ideal link)
#   controller: wifi_mpc_controller ControllerConfig (+ calibrate: fill nominal_delay,
#     tau_max, delta_p99 from the link model before the run)
#   plant: unicycle_sim PlantConfig; world: unicycle_sim WorldConfig; batch: BatchConfig
name: S3wa
description: 'Beyond the paper: wireless-aware NMPC as on the stress suite (N = 7 x 3 slots, no slew limit, plan reports, quantile tube), calibrated, 8 STAs, TWT-worst SP = 190 ms (the link of S3)'
seed: 3  # the seed of S3: the same link delay draws (paired comparison)
steps: 200
dt: 0.1
rollouts: 8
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
    phase: 0.0
  traffic:
    control_period: 0.1
    compute_time: 0.002
    compute_jitter: 0.0
  burst:
    model: none
    p: 0.128
    p_good_to_bad: 0.02
    p_bad_to_good: 0.128
    bad_snr_drop_db: 10.0
controller:
  variant: wireless_aware
  horizon: 7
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
  tightening: quantile
  # wireless-aware: the whole plan goes to the plant's plan buffer; its effect time is
  # predicted from the TWT schedule (timing: filled by calibrate); |u_k - u_k-1| limited
  packetized: true
  tube: true
  delay_prediction: twt
  playback: acknowledged
  slew_limit: null
  plan_step: 3
  coverage: 0.7
  residual_position: 0.0
  residual_heading: 0.0
  # near-hard obstacle constraints (exact penalty); the deadlock in front of the on-path
  # obstacles is removed by the reference detour (docs/controller.md)
  obstacle_slack_weight: 1000.0
  clearance_buffer: 0.005
  max_iterations: 200
  rti_qp_solver: daqp
  rti_iterations: 1
  rti_condensing_horizon: 12
  rti_step_tolerance: 1.0e-10
  stall_speed: 0.05
  reference_detour: true
  detour_margin: 0.05  # the plan acts from its effect time: start the detour earlier (N = 10 parks at 0.03)
  calibrate: true
plant:
  command_timeout: 0.5
  initial_state: null
  initial_offset: [0.0, 0.0, 0.0]
  process_noise_density: [0.0, 0.0, 0.0]
  odometry_noise_std: [0.0, 0.0, 0.0]
world:
  robot_radius: 0.1  # paper silent: our choice
  reference:
    type: lemniscate
    a: 1.5
    period: 20.0
    phase: 0.0
  obstacles:  # on the path: the crossing, right lobe at s = pi/4, left lobe at s = 3 pi/4
  - {x: 0.0, y: 0.0, radius: 0.15}
  - {x: 0.7071067811865476, y: 0.5, radius: 0.15}
  - {x: -0.7071067811865476, y: -0.5, radius: 0.15}
batch:
  # send offset after each tick [s] (fixed: bit-for-bit reproducible; 'measured': solve time)
  compute_time: 0.002
  calibration_packets: 2000
  lap_tolerance: 0.5
  residual_rollouts: 4
