# What step `step` produced (eqs. 18-22 and 28-29), published by sim_node on /metrics once the
# step has been flown. Per-UAV arrays are in UAV index order.
std_msgs/Header header
# The mission this sample belongs to, chosen by the launcher (`glo mission` prints it): every
# node ignores, and counts, the samples of any other mission on its domain.
uint64 mission
uint32 step
# sum_u lambda_u zeta_u[t], bit/J (one term of eq. 22).
float64 ee_sys_bit_per_j
# Total decoded rate over total ED power, bit/J (reading 15).
float64 ee_global_bit_per_j
# r[t] (eq. 29).
float64 team_reward
# zeta_u, bit/J (eq. 21).
float64[] zeta_bit_per_j
# Sum of decoded rates of u's EDs, bit/s.
float64[] rate_bps
# Total transmit power of u's associated EDs, W.
float64[] ed_tx_power_w
# Number of EDs associated with u, and how many of their links decode (constraint 26g).
uint32[] associated
uint32[] decoded
# R_u (eq. 28).
float64[] reward
# Whether this was the mission's last step (t + 1 = T).
bool done
# Per UAV: whether its gateway was up during the step (a lost gateway serves no ED).
bool[] gateway_up
# Per UAV: D_safe,u[t], whether it came closer than D_safe to another UAV (with a vehicle source:
# where the vehicles ended the step; the model's own moves also flag a move it had to slow down).
bool[] collision
# With a vehicle source (sim_node --vehicle-source mavlink|px4-dds|ros-pose), per UAV: whether its vehicle
# ended the step outside the area (eqs. 4-5 are checks then, never clamps), and whether its
# position was lost (no good report for 1 s; the last good one was used). Empty without one.
bool[] outside_area
bool[] position_lost
