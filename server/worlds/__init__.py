"""Worlds: ROS maps, built-in floor plans, and their 2.5D description for rendering."""
