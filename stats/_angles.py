"""The angle constant and the wrap to [0, 2π) shared by stats and entropy (plain numpy)."""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap(theta):
    """Angles (radians, any shape) wrapped to [0, 2π) (a value that rounds up to 2π becomes 0)."""
    t = np.mod(theta, TWO_PI)
    return np.where(t >= TWO_PI, 0.0, t)
