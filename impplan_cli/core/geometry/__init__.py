"""Orientations on arrays of quaternions (x, y, z, w), scipy's conventions, with their
compiled loops.

May import: numpy, numba.
"""

SMALL_ANGLE = 1e-3
"""Below this angle (rad) the rotation-vector scale factors come from their Taylor series
(in :mod:`.rotations` and in the compiled loops of :mod:`.quaternions`)."""
