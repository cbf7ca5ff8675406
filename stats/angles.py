"""The angle constant and the wrap to [0, 2π) shared by stats and entropy (plain numpy)."""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap(theta):
    """Angles (radians, any shape) wrapped to [0, 2π) (a value that rounds up to 2π becomes 0)."""
    t = np.mod(theta, TWO_PI)
    return np.where(t >= TWO_PI, 0.0, t)


def cyclic_gaps(theta):
    """(n, 4) ccw gaps of angle sets (n, 4) in ccw order: gap i from contact i to contact i + 1
    (the last back to the first), each taken modulo 2π (radians)."""
    return np.mod(np.diff(np.concatenate([theta, theta[:, :1]], axis=1), axis=1), TWO_PI)
