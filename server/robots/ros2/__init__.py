"""A ROS 2 robot (Nav2 and a camera) as a Vantage robot, over Zenoh (docs/real-robots.md)."""
