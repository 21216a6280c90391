"""The viser scene of the mission server (issue 6): started and stopped with the app's lifespan."""
