# One control period of a recorded trial: what the live topics do not carry.
# Together with /snakebot/joint_states (actual angles) and /snakebot/joint_commands (commands),
# these fields give back the whole trace of a trial. Published every period on
# /snakebot/trial/steps, stamped like the live topics (the trial time of the period's start).

builtin_interfaces/Time stamp
uint32 period                   # control period index k; time = k x 40 ms

float64[3] com_m                # centre of mass at the period's start, metres
float64[] positions_m           # sphere centres x, y, z of segments 0 (head) to 14, metres
float64[] raw_lrf_m             # the 15 raw readings exactly (LaserScan ranges are float32);
                                # metres from the sensor, +inf for nothing
float64[] held_lrf_m            # the readings held by sample-and-hold, same units
bool[] fired                    # which of the 15 sensors fired in this period
bool[] contacts                 # per segment, touching walls of side left, right, back
