"""Joint control: trajectory tracking and the hitting PID."""
