# Default parameters of link_emulator_node (ros2 run wifi6_link_emulator
# link_emulator_node --ros-args --params-file <this file>). The latency model is the
# `link` section of config_file (sections run, link, link_changes); empty config_file: the defaults.
link_emulator:
  ros__parameters:
    config_file: ""              # the node's sections (e.g. <run>/nodes/link_emulator.yaml)
    rollout: 0                   # [-] random stream, as the batch loop's rollout index
    links: [cmd]                 # one entry per emulated hop; add `odom` for the odometry path
    record_topic: wifi/latency   # per-packet records (std_msgs/Float64MultiArray)
    wait_for_record_subscribers: 0   # [-] no hop takes input before the records matched this many
    max_queue: 10000             # [-] packets in flight before new ones are dropped
    lockstep_links: [""]         # simulated time: links stamped at the lockstep's announced send instants ([""]: none; rcl's parser refuses [])
    sim_settle: 0.002            # [s] simulated time, other links: wall wait before stamping with the clock
    max_clock_step: 1.0          # [s] simulated time: largest /clock step (larger, or back: exit 1)
    realtime_priority: 0         # [-] real time: SCHED_FIFO priority of the delivery and input threads (0: off)
    cpu_latency: -1              # [us] real time: PM QoS CPU wake-up latency held while running (-1: none; 0: idle CPUs poll)
    warm_tables: false           # real time: build every access table of the command link before the inputs open
    executor: single             # rclpy executor, single | events (events: no input-overflow count)
    follow_twt_advice: false     # renegotiate the command link's TWT to the controller's advice
    advice_tolerance: 0.002      # [s] advice this close to the schedule in force is ignored
    cmd:
      input_topic: wifi/cmd_vel_tx
      output_topic: cmd_vel
      message_type: geometry_msgs/msg/Twist   # empty: taken from the graph
      reliability: best_effort   # output QoS (the lossy link)
      input_reliability: reliable
      wait_for_subscribers: 0    # [-] the input opens once the output matched this many
      depth: 1000
    odom:                        # used only when `links` names it
      input_topic: odom
      output_topic: wifi/odom_rx
      message_type: ""           # from the graph (nav_msgs/msg/Odometry)
      reliability: best_effort
      input_reliability: reliable
      wait_for_subscribers: 0    # [-] the input opens once the output matched this many
      depth: 1000
