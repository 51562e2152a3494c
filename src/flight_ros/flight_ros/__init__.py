"""The one ROS layer of the flight graph.

Every node of the graph is a :class:`flight_ros.node.FlightNode`; this package holds what they
share: the stream QoS (``qos``), message <-> array conversions (``messages``), the stamp-keyed
input join (``join``), per-tick compute timing (``timing``), and the runner that spins one node
per process or composes several in one container with intra-process delivery (``container``).
Pure cores never import it.
"""
