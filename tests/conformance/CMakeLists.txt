# Conformance against the npm MCAP / ROS 2 CDR implementations.
