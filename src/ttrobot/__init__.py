"""ttrobot: robotic table tennis in PyBullet, after "Learning to Strike for Robotic Table Tennis"."""

__version__ = "0.1.0"
