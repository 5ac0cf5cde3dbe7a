# A sequence of actions predicted by a policy from one observation (asynchronous inference).
# Row-major: data[i * action_dim + j] is action dimension j at control step start_step + i.
std_msgs/Header header

# Control step of the observation the chunk was computed from; the first action is for this step.
uint64 start_step
uint32 horizon
uint32 action_dim
string[] names
float32[] data
# Seconds the model took to compute this chunk.
float32 inference_time
# Rows at the start that were fixed to the observation's committed prefix (inpainting).
uint32 prefix_length
