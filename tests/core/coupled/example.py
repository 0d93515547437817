"""The coupled example shared by the tests: a 30 kg torso whose base frame is 6 cm from its
centre of mass, with the paper's simulated disturbance box."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.planning.limits import Limits

FloatArray = NDArray[np.float64]

X0 = np.array([0.0218, 0.0160, 0.0057, 0.0192, 0.0097, 0.0301])
"""The paper's simulated x0_max, m x3 and rad x3."""
XDOT0 = np.array([0.1729, 0.1240, 0.0635, 0.4331, 0.2396, 0.1633])
"""The paper's simulated xdot0_max, m/s x3 and rad/s x3."""
B = np.array([0.04, 0.04, 0.04, 0.1, 0.1, 0.1])
"""4 cm and 0.1 rad."""
FREE = Limits(l_d=(0.0,) * 6, u_d=(math.inf,) * 6, l_k=(0.0,) * 6, u_k=(math.inf,) * 6)
"""No actuation limits: the bounds alone decide."""
OFFSET = 0.06 * np.array([1.0, 1.0, -2.0]) / math.sqrt(6.0)
"""Centre of mass seen from the base frame, m (|OFFSET| = 6 cm)."""
BOX_INERTIA = 30.0 / 12.0 * np.diag([0.3**2 + 0.2**2, 0.6**2 + 0.2**2, 0.6**2 + 0.3**2])
"""A uniform 0.6 x 0.3 x 0.2 m box of 30 kg about its centre, kg m^2."""


def skew(c: FloatArray) -> FloatArray:
    """``[c]x``: ``skew(c) @ v == cross(c, v)``."""
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def base_inertia(
    mass: float = 30.0, offset: FloatArray = OFFSET, inertia: FloatArray = BOX_INERTIA
) -> FloatArray:
    """The 6x6 spatial inertia of a rigid body at a frame ``offset`` from its centre of mass.

    With velocities ``(v, w)`` of the frame, the kinetic energy is
    ``m |v + w x c|^2 / 2 + w^T I_c w / 2``, which gives
    ``[[m I, -m [c]x], [m [c]x, I_c - m [c]x^2]]``.
    """
    s = skew(np.asarray(offset, np.float64))
    lam = np.zeros((6, 6))
    lam[:3, :3] = mass * np.eye(3)
    lam[:3, 3:] = -mass * s
    lam[3:, :3] = mass * s
    lam[3:, 3:] = inertia - mass * s @ s
    return lam


def schedule_inputs(
    n: int = 160, change: float = 0.05, samples: int = 60
) -> tuple[np.ndarray, np.ndarray]:
    """The coupling grows over a ramp of ``samples`` (the base frame's offset from the centre
    of mass by ``change``), and the bounds step down, then up (a decrease of the gains)."""
    ramp = np.clip((np.arange(n) - 20) / samples, 0.0, 1.0)
    lam = np.stack([base_inertia(offset=OFFSET * (1.0 + change * g)) for g in ramp])
    b = np.tile(B, (n, 1))
    b[40:90] *= np.array([0.7, 0.8, 1.0, 0.6, 0.6, 1.0])
    return lam, b
