# Outcome of one trial of a genome: what `evaluate --json` prints (snakebot_ros.sim.trial).
# Published once, at the end of a recorded trial, on /snakebot/trial/summary.

builtin_interfaces/Time stamp   # trial time at the end of the trial

float64 fitness                 # 150 x displacement / goal distance (7 L); 150 = the end in 20 s
float64 distance_cm             # displacement of the centre of mass (+X, or planar in the open)
bool reached_end
uint32 wall_contacts_left       # periods in which left walls get touched anew
uint32 wall_contacts_right
uint32 wall_contacts_back
uint32 periods                  # control periods simulated (40 ms each)
float64 duration_s
bool blew_up                    # physics blew up: fitness 0, reason below
string blow_up_reason
string scene
string engine                   # physics engine of the trial: pybullet, mujoco or ode
float64[3] com_start_m          # centre of mass before the first period, metres
float64[3] com_end_m            # centre of mass after the last period, metres
string genome_json              # the genome, as its snakebot-genome/1 file
string world_json               # the perturbed world it ran in, as results store it; empty: nominal
