"""Shape kinematics of the segment trapezoids (docs/model.md, "Body kinematics"), in the
head frame.

Shape vector ``s = (a_1, b_1, ..., a_n, b_n)``: left and right actuator lengths (m).
For plate i (0 = head) the head-frame functions are its heading offset
``beta_i`` (theta_i = theta_1 + beta_i) and its centre ``p_i`` (head at the origin,
heading 0); ``q_i = p_i - mean(p)`` is the centre relative to the centre of mass
(all plates have the same mass).

Departure from the paper: eq. (1.c) writes the bend angle with sgn(l_l - l_r).
With the left actuator at +90 degrees from the heading, a shorter right side must
turn the front plate clockwise relative to the rear one, so the consistent sign is
sgn(b - a): ``phi_j = theta_j - theta_{j+1} = 2 asin((b_j - a_j) / (4 r))``, which has
the paper's cos(phi) = 1 - (a - b)^2 / (8 r^2) and is smooth through a = b.

The hot function :func:`head_frame_shape` needs no trigonometric call: sin(phi/2) is
(b - a) / (4 r) itself, and the plate directions follow by exact rotations.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model="numpy")
def head_frame_shape(s, sdot, r: float, cb, sb, beta_dot, q, q_dot) -> None:
    """Head-frame plate directions and offsets, and their rates, for shape ``s`` at ``sdot``.

    Parameters
    ----------
    s, sdot : (2n,) actuator lengths (m) and rates (m/s).
    r : plate half-width (m).
    cb, sb : (N,) out: cos and sin of the heading offsets beta_i.
    beta_dot : (N,) out: rates of beta_i (rad/s).
    q, q_dot : (N, 2) out: plate centres relative to the centre of mass, head
        frame (m), and their rates (m/s).

    The rates are linear in ``sdot`` at fixed ``s`` (the shape Jacobian times sdot).
    """
    n = s.shape[0] // 2
    npl = n + 1
    cb[0] = 1.0
    sb[0] = 0.0
    beta_dot[0] = 0.0
    px = 0.0
    py = 0.0
    pxd = 0.0
    pyd = 0.0
    q[0, 0] = 0.0
    q[0, 1] = 0.0
    q_dot[0, 0] = 0.0
    q_dot[0, 1] = 0.0
    sx = 0.0
    sy = 0.0
    sxd = 0.0
    syd = 0.0
    for j in range(n):
        a = s[2 * j]
        b = s[2 * j + 1]
        x = (b - a) / (4.0 * r)  # sin(phi_j / 2)
        ch = math.sqrt(1.0 - x * x)  # cos(phi_j / 2)
        phid = (sdot[2 * j + 1] - sdot[2 * j]) / (2.0 * r * ch)
        ell = 0.5 * (a + b)
        elld = 0.5 * (sdot[2 * j] + sdot[2 * j + 1])
        c0 = cb[j]
        s0 = sb[j]
        cg = c0 * ch + s0 * x  # gamma_j = beta_j - phi_j / 2: direction of the midline
        sg = s0 * ch - c0 * x
        gd = beta_dot[j] - 0.5 * phid
        px -= ell * cg
        py -= ell * sg
        pxd -= elld * cg - ell * gd * sg
        pyd -= elld * sg + ell * gd * cg
        cp = 1.0 - 2.0 * x * x  # cos(phi_j)
        sp = 2.0 * x * ch  # sin(phi_j)
        cb[j + 1] = c0 * cp + s0 * sp  # beta_{j+1} = beta_j - phi_j
        sb[j + 1] = s0 * cp - c0 * sp
        beta_dot[j + 1] = beta_dot[j] - phid
        q[j + 1, 0] = px
        q[j + 1, 1] = py
        q_dot[j + 1, 0] = pxd
        q_dot[j + 1, 1] = pyd
        sx += px
        sy += py
        sxd += pxd
        syd += pyd
    mx = sx / npl
    my = sy / npl
    mxd = sxd / npl
    myd = syd / npl
    for i in range(npl):
        q[i, 0] -= mx
        q[i, 1] -= my
        q_dot[i, 0] -= mxd
        q_dot[i, 1] -= myd


@njit(cache=True, error_model="numpy")
def plate_angles(s, r: float, beta) -> None:
    """Heading offsets beta_i (N,) of the plates from the head (rad), beta_1 = 0."""
    beta[0] = 0.0
    for j in range(s.shape[0] // 2):
        beta[j + 1] = beta[j] - 2.0 * math.asin((s[2 * j + 1] - s[2 * j]) / (4.0 * r))


@njit(cache=True, error_model="numpy")
def inertia_and_shape_momentum(q, q_dot, beta_dot, m: float, J: float) -> tuple[float, float]:
    """``I(s) = sum (J + m |q_i|^2)`` (kg m^2) and ``k = sum m q_i x q_dot_i + J sum beta_dot_i``.

    ``I w + k`` is the angular momentum about the centre of mass (kg m^2/s); ``k``
    is the part that shape change alone produces.
    """
    inertia = 0.0
    k = 0.0
    for i in range(q.shape[0]):
        inertia += J + m * (q[i, 0] * q[i, 0] + q[i, 1] * q[i, 1])
        k += m * (q[i, 0] * q_dot[i, 1] - q[i, 1] * q_dot[i, 0]) + J * beta_dot[i]
    return inertia, k
