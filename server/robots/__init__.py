"""Robots: the simulated RGB-D camera, panorama stitching and (later) the robot protocol."""
