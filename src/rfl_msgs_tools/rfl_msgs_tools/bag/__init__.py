"""rosbag2/MCAP bags: writing, reading, inspection and repair."""
