# The state of UAV N at step `step` that its pose does not carry, published by sim_node on
# /uavN/status next to /uavN/pose.
std_msgs/Header header
# The mission this sample belongs to, chosen by the launcher (`glo mission` prints it): every
# node ignores, and counts, the samples of any other mission on its domain.
uint64 mission
uint32 step
# kappa_u[t]: propulsion power of the UAV's last move, W (eqs. 23-24); hover power at step 0.
float64 propulsion_power_w
# Speed flown by the last move after constraint handling, m/s.
float64 speed_mps
# Whether the return-to-home failsafe flew the last move.
bool returning
# D_safe,u: another UAV is (or the last move tried to come) closer than D_safe.
bool collision
# Xi_u: within the arrival radius of the CS.
bool arrived
