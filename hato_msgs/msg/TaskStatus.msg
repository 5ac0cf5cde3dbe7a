# State of the current task episode, as detected by the simulation (or marked by an operator).
std_msgs/Header header

string task
uint32 seed
# "default" or "rare"
string init
# Increments at every reset.
uint32 episode
bool pickup
bool success
# Seconds since the last reset, in simulated time.
float64 elapsed
