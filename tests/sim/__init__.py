"""Tests of the robot side (myoreach_sim)."""
