# A node's sign of life, published on /heartbeat every 100 ms by every node of the suite while
# it runs, and once more with `leaving` set when it stops in order. A peer that is silent for
# longer than the lease (1 s) is taken as dead: a lost gateway's EDs are re-associated, a lost
# sim or association node stops the suite.
# stamp: the sender's wall clock.
std_msgs/Header header
# The mission this sample belongs to, chosen by the launcher (`glo mission` prints it): every
# node ignores, and counts, the samples of any other mission on its domain.
uint64 mission
# sim, association or gateway.
string node
# The gateway's UAV; -1 for the sim and the association node.
int32 uav
# Counts up from 0 at the node's start (a restarted node starts again at 0).
uint64 seq
# The node stops in order: its silence from now on is no failure.
bool leaving
