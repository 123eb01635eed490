# Default parameters of plant_node (ros2 run unicycle_sim plant_node --ros-args
# --params-file <this file>). The plant, world and reference come from config_file
# (sections run, plant, world of the resolved scenario); empty: the packages' defaults.
# orchestrate writes a run's own params file and node files (wifi_nmpc_bringup.graph.params).
plant:
  ros__parameters:
    config_file: ""              # the node's sections (e.g. <run>/nodes/plant.yaml of orchestrate --dry-run)
    rollout: 0                   # [-] random stream, as the batch loop's rollout index
    odom_rate: 50.0              # [Hz] in [0.1, 1000]
    marker_period: 1.0           # [s] obstacles / reference path republish period
    end_time: 0.0                # [s] stop after this plant time; 0: run until stopped
    publish_clock: false         # own /clock (simulated time, lockstep)
    lockstep_timeout: 2.0        # [s] wall time the lockstep waits for an event
    odom_through_link: false     # lockstep: the odometry crosses link 1 (graph.link_odom)
    clock_at_odometry: false     # lockstep: /clock also at odometry instants between events
    odom_link_topic: wifi/odom_rx   # link 1's odometry output, watched by the lockstep
    obstacles_through_link: false   # lockstep: the moving discs' state crosses the perception link
    obstacles_link_topic: wifi/obstacles_rx   # the perception link's output, watched by the lockstep
    wait_for_subscribers: 1      # [-] /odom subscribers needed to start
    required_subscribers: [""]   # 'topic=node' pairs needed to start
    max_linear_speed: 5.0        # [m/s] larger |linear.x| is rejected
    max_angular_speed: 10.0      # [rad/s] larger |angular.z| is rejected
    cmd_reliability: best_effort # QoS of /cmd_vel (the lossy link's output)
    command_kind: twist          # twist | twist_stamped | plan (wifi_nmpc_common.wire.COMMAND_KINDS)
    odom_reliability: reliable   # QoS of /odom and /plant/ground_truth
    frame_id: odom
    child_frame_id: base_link
