# Default parameters of controller_node (ros2 run wifi_mpc_controller controller_node
# --ros-args --params-file <this file>). The controller and world come from the
# config_file (sections controller, world of the resolved scenario); empty: the defaults.
controller:
  ros__parameters:
    config_file: ""              # the node's sections (e.g. <run>/nodes/controller.yaml)
    max_odom_age: 0.05           # [s] older odometry at a tick is waited for
    odom_wait_timeout: 0.05      # [s] wall time to wait for fresh odometry
    max_obstacle_age: 0.05       # [s] older moving-disc state at a tick is waited for (odom_wait_timeout)
    skip_without_odometry: false # tick 0 at t0 and a status per tick skipped without odometry (sim, link_odom)
    send_offset: 0.0             # [s] send the command this long after its tick (sim: the solve time)
    wait_for_cmd_subscribers: 0     # [-] no tick before the command publisher matched this many
    wait_for_status_subscribers: 0  # [-] ... and the status publisher this many
    odom_topic: odom
    odom_reliability: reliable
    obstacles_topic: obstacles/state   # the moving discs' state (wifi/obstacles_rx: over the link)
    obstacles_reliability: reliable
    cmd_reliability: reliable    # QoS of /wifi/cmd_vel_tx
    command_kind: twist          # twist | twist_stamped | plan (wifi_nmpc_common.wire.COMMAND_KINDS)
    tick_manifest: false         # sim: a tick solves once the lockstep's manifest of it is held (orchestrate: true)
    manifest_timeout: 1.0        # [s] wall wait for the manifest and what it names; then warn and solve
