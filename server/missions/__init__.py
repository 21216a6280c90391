"""Missions: the loop that drives robots, their planners and their sharing."""
