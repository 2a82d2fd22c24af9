"""Agents: hand-designed gait search and learned policies for earthworm_gym."""
