# The channel gain matrix G[t] (eqs. 8-10 and Sec. VI-A) at step `step`, in dB, row-major:
# gain_db[u * n_eds + v] is the gain between UAV u and ED v. Published by sim_node on /gains.
std_msgs/Header header
uint32 step
uint32 n_uavs
uint32 n_eds
float64[] gain_db
