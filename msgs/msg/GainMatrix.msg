# The channel gain matrix G[t] (eqs. 8-10 and Sec. VI-A) at step `step`, in dB, row-major:
# gain_db[u * n_eds + v] is the gain between UAV u and ED v. Published by sim_node on /gains.
std_msgs/Header header
# The mission this sample belongs to, chosen by the launcher (`glo mission` prints it): every
# node ignores, and counts, the samples of any other mission on its domain.
uint64 mission
uint32 step
uint32 n_uavs
uint32 n_eds
float64[] gain_db
# Per UAV: whether its gateway is up at this step (the sim hears its heartbeat); Algorithm 1
# assigns EDs to those UAVs only. Empty: every gateway is up.
bool[] gateway_up
