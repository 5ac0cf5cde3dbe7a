# Every node of one process (one DDS participant) and its endpoints; see GraphEndpoints.
string host
int32 pid
GraphEndpoints[] nodes
