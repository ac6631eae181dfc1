# Ground positions g_v of the end devices (reading 13 of docs/READINGS.md), ED index order.
# Frame `map` (ENU, REP-103), metres, z = 0. sim_node publishes it once on /eds
# (reliable, transient local, so late joiners get it).
std_msgs/Header header
# The mission this sample belongs to, chosen by the launcher (`glo mission` prints it): every
# node ignores, and counts, the samples of any other mission on its domain.
uint64 mission
geometry_msgs/Point[] positions
