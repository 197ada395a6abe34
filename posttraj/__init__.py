"""posttraj: POST II-style multibody parachute trajectories with equilibrium-point confluences."""

__version__ = "0.1.0"
