"""Velocity command to the mobile base and odometry back; the mock driver is a simulated omnidirectional base."""
