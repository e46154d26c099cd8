# Real-time mode loop timing, published by the plant once per step.
std_msgs/Header header          # stamp: simulated time t_k of the step described

float64 release_lateness        # wall time from step t_k's deadline to its release (state out) [s]
int32 command_age               # steps between t_k and the command that advanced t_k -> t_k+1 (0: answered inside its own step); -1: no command yet
float64 latency                 # wall time from state t_k out to command t_k in [s]; -1 if it was not in by the next release
bool stale_command              # command_age != 0
bool late                       # the command was older than the previous step (command_age > 1, or none)
uint32 slipped                  # periods given up at the next release (it came that many whole periods late)
uint64 stale_steps              # cumulative stale steps
uint64 late_steps               # cumulative late steps
uint64 slipped_steps            # cumulative periods given up
