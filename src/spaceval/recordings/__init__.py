"""Recorded runs (ROS 2 bags, CSV logs) as plain arrays, conditioned for the offline verdict (docs/judge.md)."""
