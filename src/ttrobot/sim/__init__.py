"""The only code that talks to PyBullet: world, launcher, camera and the arm handle."""
