# The LoRa configuration a gateway commands for all of its EDs at step `step` (reading 3):
# one spreading factor and one transmit power, from the scenario's action tables.
# Published by gateway_node on /uavN/lora_config.
std_msgs/Header header
# The mission this sample belongs to, chosen by the launcher (`glo mission` prints it): every
# node ignores, and counts, the samples of any other mission on its domain.
uint64 mission
uint32 step
# Spreading factor, 7..12 (Table III).
uint8 spreading_factor
# ED transmit power in dBm, one of the scenario's lora.tp_dbm values.
float64 tx_power_dbm
# Whether the gateway's return guard flew this step's move (it took over, reading 18).
bool returning
