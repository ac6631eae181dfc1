# The gain-based assignment A[t] (Algorithm 1) at step `step`, published by association_node
# on /association: uav_of_ed[v] is the UAV that serves ED v, -1 for none.
std_msgs/Header header
# The mission this sample belongs to, chosen by the launcher (`glo mission` prints it): every
# node ignores, and counts, the samples of any other mission on its domain.
uint64 mission
uint32 step
int32[] uav_of_ed
# Number of EDs each UAV serves (Lambda_u <= Lambda_max).
uint32[] load
