"""ROS 2 edges shared by the nodes, the bring-up and the tests: message codecs and process management."""
