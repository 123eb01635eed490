name: S3tp
description: "Beyond the paper: Tube-MPC (paper tightening rule), 8 STAs, TWT-worst SP = 190 ms"
seed: 6
steps: 200
dt: 0.1
rollouts: 8
link:
  enabled: true
  contention:
    n_stations: 8
  twt:
    enabled: true
    wake_interval: 0.19            # [s] the paper's SP
    wake_duration: 0.005         # [s]
    phase: 0.0                   # [s]
controller:
  variant: tube
  tightening: paper
  calibrate: true
  horizon: 10
  dt: 0.1
  Q: [10.0, 10.0, 1.0]
  R: [1.0, 0.5]
  v_max: 0.8                    # [m/s]
  omega_max: 2.0                # [rad/s] paper silent
  backend: rti
  integrator: rk4
  obstacle_slack_weight: 10.0   # soft obstacle constraints (L1 exact penalty): hard ones deadlock behind on-path obstacles
plant:
  command_timeout: 0.5          # [s] brake when no command took effect for this long (diff_drive_controller default)
  initial_state: null           # null: start on the reference at t = 0, (1.5, 0, pi/2)
  initial_offset: [0.0, 0.0, 0.0]
  process_noise_density: [0.0, 0.0, 0.0]   # [m/sqrt(s), m/sqrt(s), rad/sqrt(s)]
  odometry_noise_std: [0.0, 0.0, 0.0]      # [m, m, rad]
world:
  robot_radius: 0.1             # [m] paper silent; our choice
  reference:
    type: lemniscate
    a: 1.5                      # [m]
    period: 20.0                # [s] one lap in 200 steps of 0.1 s
    phase: 0.0                  # [rad] start at the right tip (1.5, 0)
  obstacles:                    # [m] three r = 0.15 m discs on the path
    - {x: 0.0, y: 0.0, radius: 0.15}                  # the crossing
    - {x: 0.7071067811865476, y: 0.5, radius: 0.15}   # right lobe, s = pi/4
    - {x: -0.7071067811865476, y: -0.5, radius: 0.15} # left lobe, s = 3 pi/4
batch:
  compute_time: 0.002           # [s] send offset after each tick (fixed: bit-for-bit reproducible)
  calibration_packets: 2000
  lap_tolerance: 0.5            # [m]
