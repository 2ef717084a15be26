"""File formats in and out: map files, scenario files, ROS 2 bags, and atomic writes of every output."""
