# What the recorder is doing, published at 1 Hz and on every change.
std_msgs/Header header

bool recording
string episode
string path
uint32 episodes_saved
uint32 episodes_discarded
uint64 messages
uint64 drops
string last_error
