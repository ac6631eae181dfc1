# What gateway `uav` observes of its own cell at step `step` (eq. 25): its associated EDs in ED
# index order, their positions (frame `map`, metres) and their gains in dB. Published by
# association_node on /uavN/associated_eds.
std_msgs/Header header
# The mission this sample belongs to, chosen by the launcher (`glo mission` prints it): every
# node ignores, and counts, the samples of any other mission on its domain.
uint64 mission
uint32 step
uint32 uav
uint32[] ed_ids
geometry_msgs/Point[] positions
float64[] gain_db
