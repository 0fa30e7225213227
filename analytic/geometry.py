"""Pose kinematics (9) and the contact points of both wheels and the caster (10).

Conventions (eq. 9): the heading is h = (cos alpha, sin alpha); the left normal
n = (-sin alpha, cos alpha). B lies on the axle; the left wheel contact L is
l_L to the left of B, the right one P is l_P to the right, the caster K is l_K
ahead of the axle, on the perpendicular through the axle midpoint, and the
centre of gravity T is l_T ahead of B.

    L = B + l_L n          P = B - l_P n
    K = B + l_K h - a n,   a = (l_P - l_L) / 2
    T = B + l_T h

The printed eq. (10) differs (see docs/errata.md, E8/E9);
:func:`contact_points_as_printed` keeps it for the record and its tests.
"""

from __future__ import annotations

import numpy as np

from .params import Params


__all__ = ["heading", "left_normal", "contact_points", "contact_points_as_printed"]


def heading(alpha):
    """Unit heading (n, 2) for alpha (n,).

    Args:
        alpha: (n,) headings [rad] (or a scalar).

    Returns:
        (n, 2) h = (cos alpha, sin alpha).
    """
    alpha = np.asarray(alpha, dtype=float)
    return np.stack([np.cos(alpha), np.sin(alpha)], axis=-1)


def left_normal(alpha):
    """Unit left normal (n, 2) for alpha (n,).

    Args:
        alpha: (n,) headings [rad] (or a scalar).

    Returns:
        (n, 2) n = (-sin alpha, cos alpha).
    """
    alpha = np.asarray(alpha, dtype=float)
    return np.stack([-np.sin(alpha), np.cos(alpha)], axis=-1)


def contact_points(p: Params, x_B, y_B, alpha) -> dict[str, np.ndarray]:
    """World positions of L, P, K and T.

    Args:
        p: parameters (l_L, l_P, l_K, l_T used).
        x_B, y_B, alpha: (n,) pose of B [m, m, rad].
    Returns:
        ``{"L": (n, 2), "P": (n, 2), "K": (n, 2), "T": (n, 2)}`` [m].
    """
    B = np.stack([np.asarray(x_B, float), np.asarray(y_B, float)], axis=-1)
    h, n = heading(alpha), left_normal(alpha)
    a = 0.5 * (p.l_P - p.l_L)
    return {
        "L": B + p.l_L * n,
        "P": B - p.l_P * n,
        "K": B + p.l_K * h - a * n,
        "T": B + p.l_T * h,
    }


def contact_points_as_printed(p: Params, x_B, y_B, alpha) -> dict[str, np.ndarray]:
    """Eq. (10a-c) exactly as printed (wrong except at alpha = pi/2 + k*pi; errata E8, E9).

    Args:
        p: the parameters (l_L, l_P, l_K).
        x_B: (n,) x of point B [m].
        y_B: (n,) y of point B [m].
        alpha: (n,) the heading [rad].

    Returns:
        {"L", "P", "K"} -> (n, 2) points [m] as the printed equation gives them.
    """
    x_B, y_B, alpha = (np.asarray(v, dtype=float) for v in (x_B, y_B, alpha))
    a = 0.5 * (p.l_P - p.l_L)
    gamma = np.arctan(a / p.l_K) if p.l_K != 0 else np.sign(a) * np.pi / 2
    c = np.hypot(a, p.l_K)
    return {
        "L": np.stack([x_B - p.l_L * np.sin(alpha), y_B - p.l_L * np.cos(alpha)], -1),
        "P": np.stack([x_B + p.l_P * np.sin(alpha), y_B + p.l_P * np.cos(alpha)], -1),
        "K": np.stack([x_B - c * np.sin(alpha - gamma), y_B + c * np.cos(alpha - gamma)], -1),
    }
