# The topics of one node, shared by hato's runtime so that `hato topic list` works without the DDS
# built-in discovery readers. Published transient-local on the topic "hato_graph_info".
string node_namespace
string node_name
# Parallel arrays: fully qualified topic name and ROS type ("pkg/msg/Type").
string[] publisher_topics
string[] publisher_types
string[] subscriber_topics
string[] subscriber_types
