# Every ROS parameter of the two nodes, with its default (the same as the nodes' command-line
# defaults). Use: ros2 launch snakebot_ros snakebot.launch.py params_file:=THIS_FILE, or
# NODE --ros-args --params-file THIS_FILE.
sim_node:
  ros__parameters:
    mode: realtime            # realtime (25 Hz on the wall clock) or lockstep (sim time)
    scene: corridor           # a shipped scene name or a scene JSON file
    engine: pybullet          # pybullet, mujoco or ode
    duration_s: 20.0          # trial length, seconds
    lrf_orientation_deg: 0.0  # sensor orientation when no genome is given, degrees
    lrf_range_cm: 69.0        # sensor range when no genome is given (L), centimetres
controller:
  ros__parameters:
    genome: ''                # genome JSON file (or --genome)
    sensor_qos: reliable      # reliable or best_effort
    readings_timeout_s: 0.2   # hold the last command after this long without readings, s
