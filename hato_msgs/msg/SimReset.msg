# A request to reset the simulation. Empty task keeps the current task; seed < 0 draws the next seed.
std_msgs/Header header

string task
int64 seed
string init
