# Start-up handshake of the lockstep graph (docs/architecture.md "Start-up"): one node's data
# endpoints and how many peers each has matched. Published by every graph node (reliable,
# transient local, depth 1) whenever a count changes; the plant starts stepping only when
# every endpoint of every expected node has matched every peer the reports say it has.
# header.stamp: steady time of the report (not used for ordering).
std_msgs/Header header
# Node name (without namespace), e.g. "controller".
string node
# Fully qualified topic of each endpoint.
string[] topics
# True: a publisher (matched = subscriptions matched); false: a subscription (matched =
# publishers matched).
bool[] is_publisher
# Matched peers of each endpoint (dimensionless counts).
uint32[] matched
