"""What the default pre-strike pose reaches of the strike window, for the tests that sweep it."""

# The default pre-strike pose (handle to +y) reaches the strike window for y >= 0.55 m: left of
# that the wrist is out of stretch or J5 would fold the handle onto the forearm (the default
# launcher's balls cross at y >= 0.47, z <= 0.30, where it reaches).
REACHED_Y_MIN_M = 0.55
