# Every ROS parameter of the two nodes, with its default (the same as the nodes' command-line
# defaults). A value overrides the node's option (or genome) unless it is the default.
# Use: ros2 launch snakebot_ros snakebot.launch.py params_file:=THIS_FILE,
# python -m snakebot_ros.ros.launching params_file:=THIS_FILE, or
# NODE --ros-args --params-file THIS_FILE. Both launchers set mode from their own argument,
# and use_sim_time (true for the controller in lockstep); ROS declares use_sim_time itself.
sim_node:
  ros__parameters:
    genome: ''                # genome or steered gait file for the sensors; '': lrf_*
    mode: realtime            # realtime (25 Hz on the wall clock) or lockstep (sim time)
    scene: ''                 # a shipped scene or a scene file; '': the genome's, or corridor
    engine: ''                # pybullet, mujoco or ode; '': the genome's, or pybullet
    duration_s: 20.0          # trial length, seconds; 0 runs until stopped
    perturb_set: default      # perturbation set that world draws from
    world: -1                 # seed of a perturbed world; -1: the nominal world
    latency_ms: 0.0           # publish states and scans this much later, milliseconds
    drop_rate: 0.0            # share of states and scans lost (seeded)
    start_on_command: false   # real time: hold the start pose until the first command
    summary: ''               # write each finished trial's JSON summary to this file
    exit_when_done: false     # exit when the trial is over (else wait for /snakebot/reset)
    markers_hz: 5.0           # 3-D scene on /snakebot/markers and to Foxglove, Hz; 0: off
    foxglove_port: -1         # stream the scene to Foxglove on this port; -1: off, 0: any free
    lrf_orientation_deg: 0.0  # sensor orientation when no genome is given, degrees
    lrf_range_cm: 69.0        # sensor range when no genome is given (L), centimetres
    lrf_threshold_deg: 0.0    # firing threshold when no genome is given (markers), degrees
controller:
  ros__parameters:
    genome: ''                # genome or steered gait file, read with --managed
    sensor_qos: reliable      # reliable or best_effort
    readings_timeout_s: 0.2   # hold the last command after this long without readings, s
