# The bad-input corpus: each case must end with exit status 2 and exactly one line on
# stderr, no traceback (tests/faults/test_bad_input_corpus.py). `expect` is a piece of
# that line (case-insensitive), so the case fails for the right reason.
# Placeholders: {tmp} a fresh directory of the case, {scenario} the case's scenario file
# (`scenario`: the shipped `base` with `set` dotted keys replaced, `delete` keys removed,
# `append` text added), {unwritable} a path no one can create, {file} a regular file,
# {random_bag} a directory holding random bytes named like a bag, {lib} the ament
# prefix's lib/ directory (node executables).
# --- command-line flags
- {id: orchestrate-timeout-negative, command: [orchestrate, S2, --timeout, "-1"], expect: "--timeout"}
- {id: orchestrate-timeout-nan, command: [orchestrate, S2, --timeout, nan], expect: "--timeout"}
- {id: orchestrate-duration-zero, command: [orchestrate, S2, --duration, "0"], expect: "--duration"}
- {id: orchestrate-duration-inf, command: [orchestrate, S2, --duration, inf], expect: "--duration"}
- {id: orchestrate-domain-too-large, command: [orchestrate, S2, --domain-id, "300"], expect: "--domain-id"}
- {id: orchestrate-rollout-negative, command: [orchestrate, S2, --rollout, "-1"], expect: "--rollout"}
- {id: orchestrate-time-mode, command: [orchestrate, S2, --time-mode, fast], expect: "--time-mode"}
- {id: orchestrate-unknown-flag, command: [orchestrate, S2, --frobnicate], expect: "unrecognized"}
- {id: orchestrate-unknown-scenario, command: [orchestrate, S99, --dry-run, --output, "{tmp}"], expect: "no shipped scenario"}
- {id: orchestrate-output-unwritable, command: [orchestrate, S2, --output, "{unwritable}"], expect: "--output"}
- {id: orchestrate-dry-run-output-unwritable, command: [orchestrate, S2, --dry-run, --output, "{file}/run"], expect: "--output"}
- {id: experiment-workers-1000, command: [experiment, --workers, "1000", --output, "{tmp}"], expect: "--workers"}
- {id: experiment-workers-0, command: [experiment, --workers, "0", --output, "{tmp}"], expect: "--workers"}
- {id: experiment-rollouts-0, command: [experiment, --scenarios, S1, --rollouts, "0", --output, "{tmp}"], expect: "rollouts"}
- {id: experiment-steps-negative, command: [experiment, --scenarios, S1, --steps, "-5", --output, "{tmp}"], expect: "steps"}
- {id: experiment-backend, command: [experiment, --scenarios, S1, --backend, nosuch, --output, "{tmp}"], expect: "backend"}
- {id: experiment-compute-time, command: [experiment, --scenarios, S1, --compute-time, abc, --output, "{tmp}"], expect: "compute"}
- {id: experiment-output-unwritable, command: [experiment, --scenarios, S1, --output, "{unwritable}"], expect: "--output"}
- {id: experiment-output-under-file, command: [experiment, --scenarios, S1, --output, "{file}/out"], expect: "--output"}
- {id: experiment-unknown-scenario, command: [experiment, --scenarios, S99, --output, "{tmp}"], expect: "no shipped scenario"}
- {id: experiment-workers-text, command: [experiment, --workers, many], expect: "--workers"}
- {id: design-packets-0, command: [design, --stas, "8", --twt-interval, "0.1", --packets, "0"], expect: "--packets"}
- {id: design-d-bar-negative, command: [design, --d-bar, "-1", --delta-p99, "0.01"], expect: "--d-bar"}
- {id: design-d-bar-nan, command: [design, --d-bar, nan, --delta-p99, "0.01"], expect: "--d-bar"}
- {id: design-stas-0, command: [design, --stas, "0", --twt-interval, "0.1"], expect: "--stas"}
- {id: design-no-arguments, command: [design], expect: "give --paper"}
- {id: design-horizon-500, command: [design, --paper, --horizon, "500"], expect: "does not fit this machine"}
- {id: design-link-config-duplicate-key, command: [design, --stas, "8", --twt-interval, "0.1", --link-config, "{scenario}"], scenario: {base: S2, append: "seed: 9\n"}, expect: "duplicate key"}
- {id: characterise-packets-0, command: [characterise, --packets, "0", --out, "{tmp}"], expect: "--packets"}
- {id: characterise-range-reversed, command: [characterise, --min-ms, "300", --max-ms, "100", --out, "{tmp}"], expect: "--max-ms"}
- {id: characterise-stations-0, command: [characterise, --stations, "0", --out, "{tmp}"], expect: "--stations"}
- {id: characterise-out-unwritable, command: [characterise, --packets, "10", --out, "{unwritable}"], expect: "--out"}
- {id: characterise-config-missing, command: [characterise, --config, "{tmp}/none.yaml", --out, "{tmp}"], expect: "--config"}
- {id: analyse-missing-bag, command: [analyse, "{tmp}/no_bag"], expect: "no_bag"}
- {id: analyse-random-bytes, command: [analyse, "{random_bag}"], expect: "random_bag"}
- {id: analyse-json-unwritable, command: [analyse, "{random_bag}", --json, "{unwritable}/a.json"], expect: "--json"}
- {id: analyse-figures-unwritable, command: [analyse, "{random_bag}", --figures, "{file}/figs"], expect: "--figures"}
- {id: recover-random-bytes, command: [recover_bag, "{random_bag}"], expect: "not an MCAP file"}
- {id: recover-missing, command: [recover_bag, "{tmp}/no_bag"], expect: "not a directory"}
- {id: recover-empty-directory, command: [recover_bag, "{tmp}"], expect: "{tmp}"}
- {id: recover-output-unwritable, command: [recover_bag, "{random_bag}", --output, "{unwritable}/bag"], expect: "--output"}
- {id: replay-missing, command: [replay, "{tmp}/no_bag"], expect: "no_bag"}
# --- scenario files (loaded and validated by orchestrate --dry-run)
- {id: scenario-duplicate-key, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, append: "seed: 7\n"}, expect: "duplicate key 'seed'"}
- {id: scenario-duplicate-nested-key, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, append: "batch:\n  compute_time: 0.002\n  compute_time: 0.004\n", delete: [batch]}, expect: "duplicate key 'compute_time'"}
- {id: scenario-no-seed, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, delete: [seed]}, expect: "seed"}
- {id: scenario-seed-negative, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {seed: -1}}, expect: "seed"}
- {id: scenario-seed-float, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {seed: 1.5}}, expect: "seed"}
- {id: scenario-dt-zero, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {dt: 0.0}}, expect: "dt"}
- {id: scenario-dt-nan, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {dt: .nan}}, expect: "dt"}
- {id: scenario-steps-zero, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {steps: 0}}, expect: "steps"}
- {id: scenario-horizon-zero, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {controller.horizon: 0}}, expect: "controller.horizon"}
- {id: scenario-horizon-500, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {controller.horizon: 500}}, expect: "does not fit this machine"}
- {id: scenario-variant, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {controller.variant: magic}}, expect: "controller.variant"}
- {id: scenario-v-max-inf, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {controller.v_max: .inf}}, expect: "controller.v_max"}
- {id: scenario-unknown-key, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {colour: blue}}, expect: "colour"}
- {id: scenario-twt-interval-negative, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S2, set: {link.twt.wake_interval: -0.1}}, expect: "link.twt.wake_interval"}
- {id: scenario-stations-zero, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S2, set: {link.contention.n_stations: 0}}, expect: "n_stations"}
- {id: scenario-obstacle-radius-negative, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {world.obstacles: [{x: 0.0, y: 0.0, radius: -0.1}]}}, expect: "radius"}
- {id: scenario-start-inside-obstacle, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {base: S1, set: {plant.initial_state: [0.0, 0.0, 0.0]}}, expect: "inside"}
- {id: scenario-not-a-mapping, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {text: "- just\n- a list\n"}, expect: "mapping"}
- {id: scenario-bad-yaml, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {text: "name: [unclosed\n"}, expect: "not valid YAML"}
- {id: scenario-binary, command: [orchestrate, "{scenario}", --dry-run, --output, "{tmp}"], scenario: {text: "\u0000\u00ff\u00fe"}, expect: "scenario"}
# --- node parameters (rejected at start: one line, exit 2)
- {id: recorder-flush-period-zero, command: ["{lib}/wifi_nmpc_bringup/recorder_node", --ros-args, -p, "flush_period:=0.0", -p, "output:={tmp}/bag"], expect: "flush_period"}
- {id: recorder-output-unwritable, command: ["{lib}/wifi_nmpc_bringup/recorder_node", --ros-args, -p, "output:={unwritable}/bag"], expect: "output"}
- {id: recorder-output-missing, command: ["{lib}/wifi_nmpc_bringup/recorder_node"], expect: "output"}
- {id: link-depth-zero, command: ["{lib}/wifi6_link_emulator/link_emulator_node", --ros-args, -p, "cmd.depth:=0"], expect: "cmd.depth"}
- {id: link-max-queue-zero, command: ["{lib}/wifi6_link_emulator/link_emulator_node", --ros-args, -p, "max_queue:=0"], expect: "max_queue"}
- {id: orchestrate-domain-negative, command: [orchestrate, S2, --domain-id, "-1"], expect: "--domain-id"}
