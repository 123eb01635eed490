# Scenario S2advice: S2 (8 STAs, TWT SP = 100 ms = h, standard NMPC) with the latency monitor
# and its TWT advice applied: the link (the station's TWT agreement) is renegotiated to the wake
# offset and duration the controller advises, once advice_after seconds have passed (issue 12).
# In real time (orchestrate S2advice --time-mode real) the schedule starts with the link node,
# so the commands first miss the service period; the renegotiation brings them back into it.
# The new section: monitor (wifi_mpc_controller.monitor_config.MonitorConfig); feedback: the
# plant's echo of each command it received (/plant/cmd_received), matched to the sends.
name: S2advice
description: S2 with the latency monitor (feedback) and its TWT advice applied after 8 s
seed: 2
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
    wake_interval: 0.1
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
  variant: nmpc
  horizon: 10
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
  tightening: state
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
  detour_margin: 0.03
  calibrate: false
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
monitor:
  enabled: true
  source: feedback
  window: 4.0
  min_samples: 6
  confidence: 0.95
  loss_timeout: 0.5
  interval_min: 0.01
  interval_max: 0.5
  interval_step: 0.0005
  coherence: 0.95
  change_threshold: 4.0
  change_count: 3
  change_floor: 0.002
  # the exceedance test (shifts below the floor, e.g. 8 -> 32 STAs) and the fit's rate
  change_quantile: 0.75
  change_block: 14
  change_alpha: 1.0e-5
  change_reference: 60.0
  change_resolution: 1.0e-4
  fit_every: 1.0
  adapt: false  # the standard NMPC has no delay figures to retune
  rate_up: 0.2
  rate_down: 0.05
  hysteresis: 0.1
  hysteresis_abs: 0.001
  advice_margin: 0.0015
  advice_after: 8.0
  apply_advice: true
  advice_tolerance: 0.002
