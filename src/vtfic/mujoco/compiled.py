"""The MuJoCo plant's own arithmetic, compiled (``run.backend: numba``): the six legs' forward
kinematics (warm-started Newton), the plates' twist from the strut rates, and the whole measurement
(`sense`: feet, wheel forces, attitude, the terrain under the hubs).

`forward_legs` is `vtfic.kinematics.StewartKinematics.forward` followed by
`twist` for the ``(6, 6)`` batch of a robot, transcribed
step for step: the same residual, the same stopping rules over all legs together, the same rotation
update (first order plus one Newton–Schulz step below 0.05 rad, Rodrigues above).  The 6 × 6 systems
are solved by Gaussian elimination with partial pivoting, as LAPACK's ``gesv`` does, so the two agree
to round-off (``tests/test_mujoco_compiled.py``).
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels import kernel
from ..terrain.compiled import sample

#: forward_legs's return codes below zero
NOT_CONVERGED, SINGULAR = -1, -2
CLOSURE_EVERY = 10  # control periods between loop-closure residual samples
WARNING_EVERY = 10  # control periods between checks of MuJoCo's (cumulative) warning counters


@kernel
def _solve6(A, b, out, work):
    """x = A⁻¹·b for one 6 × 6 system (partial pivoting); returns False on a zero pivot."""
    n = 6
    for r in range(n):
        for c in range(n):
            work[r, c] = A[r, c]
        work[r, n] = b[r]
    for k in range(n):
        piv = k
        best = abs(work[k, k])
        for r in range(k + 1, n):
            if abs(work[r, k]) > best:
                best, piv = abs(work[r, k]), r
        if best == 0.0:
            return False
        if piv != k:
            for c in range(n + 1):
                work[k, c], work[piv, c] = work[piv, c], work[k, c]
        for r in range(k + 1, n):
            factor = work[r, k] / work[k, k]
            for c in range(k, n + 1):
                work[r, c] -= factor * work[k, c]
    for r in range(n - 1, -1, -1):
        acc = work[r, n]
        for c in range(r + 1, n):
            acc -= work[r, c] * out[c]
        out[r] = acc / work[r, r]
    return True


@kernel
def _lengths_and_jacobian(R, p, base, plate, ell, J):
    """Strut lengths ℓ [m] (6, 6) and Jacobians J (6, 6, 6) of six legs at plate poses (R, p)."""
    for leg in range(6):
        for j in range(6):
            b0 = R[leg, 0, 0] * plate[j, 0] + R[leg, 0, 1] * plate[j, 1] + R[leg, 0, 2] * plate[j, 2]
            b1 = R[leg, 1, 0] * plate[j, 0] + R[leg, 1, 1] * plate[j, 1] + R[leg, 1, 2] * plate[j, 2]
            b2 = R[leg, 2, 0] * plate[j, 0] + R[leg, 2, 1] * plate[j, 1] + R[leg, 2, 2] * plate[j, 2]
            s0 = p[leg, 0] + b0 - base[j, 0]
            s1 = p[leg, 1] + b1 - base[j, 1]
            s2 = p[leg, 2] + b2 - base[j, 2]
            length = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
            ell[leg, j] = length
            n0, n1, n2 = s0 / length, s1 / length, s2 / length
            J[leg, j, 0], J[leg, j, 1], J[leg, j, 2] = n0, n1, n2
            J[leg, j, 3] = b1 * n2 - b2 * n1
            J[leg, j, 4] = b2 * n0 - b0 * n2
            J[leg, j, 5] = b0 * n1 - b1 * n0


@kernel
def _mm3(A, B, out):
    """out = A·B for 3 × 3 matrices (out must not alias A or B)."""
    for r in range(3):
        for c in range(3):
            out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]


@kernel
def _rotate(w, R, big, scratch):
    """R ← exp([w]×)·R for one leg: Rodrigues when ``big``, else first order and one Newton–Schulz step."""
    wx, wx2, G, Rn, RRt = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
    wx[0, 0], wx[1, 1], wx[2, 2] = 0.0, 0.0, 0.0
    wx[0, 1], wx[0, 2], wx[1, 2] = -w[2], w[1], -w[0]
    wx[1, 0], wx[2, 0], wx[2, 1] = w[2], -w[1], w[0]
    _mm3(wx, wx, wx2)
    if big:
        th2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
        th = math.sqrt(th2)
        if th2 < 1e-16:
            a, b = 1.0, 0.5
        else:
            a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
        for r in range(3):
            for c in range(3):
                G[r, c] = (1.0 if r == c else 0.0) + a * wx[r, c] + b * wx2[r, c]
        _mm3(G, R, Rn)
    else:
        for r in range(3):
            for c in range(3):
                G[r, c] = wx[r, c] + 0.5 * wx2[r, c]
        _mm3(G, R, RRt)
        for r in range(3):
            for c in range(3):
                RRt[r, c] += R[r, c]  # R + (wx + ½wx²)·R
        for r in range(3):
            for c in range(3):
                G[r, c] = RRt[r, 0] * RRt[c, 0] + RRt[r, 1] * RRt[c, 1] + RRt[r, 2] * RRt[c, 2]
        _mm3(G, RRt, Rn)
        for r in range(3):
            for c in range(3):
                Rn[r, c] = 1.5 * RRt[r, c] - 0.5 * Rn[r, c]
    for r in range(3):
        for c in range(3):
            R[r, c] = Rn[r, c]


@kernel
def forward_legs(lengths, rates, R, p, base, plate, tol, max_iter, J, twist_z):
    """Six legs' plate poses from strut lengths [m] (R, p updated in place from the warm start), the
    Jacobians J of the last iteration, and the plates' vertical velocity [m/s] from the strut rates.

    Returns the Newton iterations, or ``NOT_CONVERGED`` / ``SINGULAR``."""
    ell = np.empty((6, 6))
    resid = np.empty((6, 6))
    step = np.empty((6, 6))
    work = np.empty((6, 7))
    scratch = np.empty((5, 3, 3))
    iterations = NOT_CONVERGED
    for it in range(max_iter + 1):
        _lengths_and_jacobian(R, p, base, plate, ell, J)
        err = 0.0
        for leg in range(6):
            for j in range(6):
                resid[leg, j] = lengths[leg, j] - ell[leg, j]
                err = max(err, abs(resid[leg, j])) if math.isfinite(resid[leg, j]) else math.inf
        if err <= tol:
            iterations = it
            break
        if it == max_iter or not math.isfinite(err):
            break
        for leg in range(6):
            if not _solve6(J[leg], resid[leg], step[leg], work):
                return SINGULAR
        largest = 0.0
        rot = 0.0
        for leg in range(6):
            for k in range(6):
                largest = max(largest, abs(step[leg, k]))
            for k in range(3, 6):
                rot = max(rot, abs(step[leg, k]))
        for leg in range(6):
            for k in range(3):
                p[leg, k] += step[leg, k]
            _rotate(step[leg, 3:], R[leg], rot > 0.05, scratch)
        if largest <= tol:
            iterations = it + 1
            break
    if iterations < 0:
        return NOT_CONVERGED
    velocity = np.empty(6)
    for leg in range(6):
        if not _solve6(J[leg], rates[leg], velocity, work):
            return SINGULAR
        twist_z[leg] = velocity[2]
    return iterations


#: sense()'s robot values, in ``body`` order
(B_SPEED, B_HEIGHT, B_PITCH, B_ROLL, B_PITCH_RATE, B_ROLL_RATE) = range(6)


@kernel
def quat_to_matrix(q, R):
    """R_WB (3, 3) from a unit quaternion (w, x, y, z), as ``mju_quat2Mat``."""
    if q[0] == 1.0 and q[1] == 0.0 and q[2] == 0.0 and q[3] == 0.0:
        for r in range(3):
            for c in range(3):
                R[r, c] = 1.0 if r == c else 0.0
        return
    q00, q01, q02, q03 = q[0] * q[0], q[0] * q[1], q[0] * q[2], q[0] * q[3]
    q11, q12, q13 = q[1] * q[1], q[1] * q[2], q[1] * q[3]
    q22, q23, q33 = q[2] * q[2], q[2] * q[3], q[3] * q[3]
    R[0, 0] = q00 + q11 - q22 - q33
    R[1, 1] = q00 - q11 + q22 - q33
    R[2, 2] = q00 - q11 - q22 + q33
    R[0, 1] = 2 * (q12 - q03)
    R[0, 2] = 2 * (q13 + q02)
    R[1, 0] = 2 * (q12 + q03)
    R[1, 2] = 2 * (q23 - q01)
    R[2, 0] = 2 * (q13 - q02)
    R[2, 1] = 2 * (q23 + q01)


@kernel
def sense(
    sd,
    xpos,
    adr,
    force_adr,
    wheel_bodies,
    R,
    p,
    base,
    plate,
    fork,
    r,
    tt,
    J,
    R_WB,
    foot,
    rate,
    force,
    hub_x,
    h,
    s,
    body,
):
    """One measurement of the robot from MuJoCo's sensor data ``sd`` and body positions ``xpos``
    (MujocoPlant._measure): the plates' poses (R, p, in place) and J by forward kinematics, foot heights
    [m], plate vertical velocities [m/s], wheel forces along the body's z [N], hub x [m] with the terrain
    h [m] and slope s [-] under them, R_WB, and ``body``: speed [m/s], height [m], pitch, roll [rad] and
    their rates [rad/s].  ``adr``: the sensor addresses length, rate, quat, gyro, pos, linvel.

    Returns the Newton iterations, or ``NOT_CONVERGED`` / ``SINGULAR``."""
    length0, rate0, quat0, gyro0, pos0, vel0 = adr[0], adr[1], adr[2], adr[3], adr[4], adr[5]
    lengths = sd[length0 : length0 + 36].reshape(6, 6)
    rates = sd[rate0 : rate0 + 36].reshape(6, 6)
    it = forward_legs(lengths, rates, R, p, base, plate, 1e-7, 20, J, rate)
    if it < 0:
        return it
    quat_to_matrix(sd[quat0 : quat0 + 4], R_WB)
    for leg in range(6):
        foot[leg] = p[leg, 2] - fork * R[leg, 2, 2] - r
        a = force_adr[leg]
        force[leg] = sd[a] * R_WB[0, 2] + sd[a + 1] * R_WB[1, 2] + sd[a + 2] * R_WB[2, 2]
        hub_x[leg] = xpos[wheel_bodies[leg], 0]
    out = np.empty(3)
    for leg in range(6):
        sample(tt, leg, hub_x[leg], out)
        h[leg], s[leg] = out[0], out[1]
    body[B_SPEED] = sd[vel0]
    body[B_HEIGHT] = sd[pos0 + 2]
    body[B_PITCH] = math.asin(R_WB[2, 0])
    body[B_ROLL] = math.asin(R_WB[2, 1])
    body[B_PITCH_RATE] = -sd[gyro0 + 1]
    body[B_ROLL_RATE] = sd[gyro0]
    return it


@kernel
def drive(foot, rate, lengths, v, stuck, period, lag, lo, hi, offset2, r, fork, lead, ctrl, actuators, set_ctrl):
    """One control period of the six legs' foot references (`MujocoPlant.step`, the fused MuJoCo loop and the
    bound's rollouts), in place.

    ``v`` (6,) [m/s]: the commanded foot velocities, already within the velocity limits.  Each leg's velocity
    follows it through the actuator's first-order lag (``lag``: the fraction of the step taken per period; 1:
    no lag), is zero where ``stuck``, and moves the reference ``foot`` (6,) [m] over ``period`` [s] within
    [``lo``, ``hi``] [m]; a reference that meets an end stops there with its ``rate`` (6,) [m/s] zero.  The level
    plates' strut ``lengths`` (6, 6) [m] follow by the inverse kinematics, √(offset2 + (foot + r + fork)²) with
    the wheel radius ``r`` and the fork's length ``fork`` [m]; with ``set_ctrl`` the ``pd`` servos get the
    position set-points length + lead·rate [m] in ``ctrl[actuators]`` (lead = kv/kp [s]: MuJoCo's position
    actuator has no velocity input), the rate being the length's change over the period.  Returns how many
    references met an end."""
    hits = 0
    for leg in range(6):
        w = v[leg]
        if stuck[leg]:
            w = 0.0
        elif lag < 1.0:
            w = rate[leg] + lag * (w - rate[leg])
        ref = foot[leg] + w * period
        if ref < lo or ref > hi:
            hits += 1
            foot[leg] = min(max(ref, lo), hi)
            rate[leg] = 0.0
        else:
            foot[leg] = ref
            rate[leg] = w
        depth = -(foot[leg] + r + fork)
        for j in range(6):
            new = math.sqrt(offset2[j] + depth * depth)
            if set_ctrl:
                ctrl[actuators[6 * leg + j]] = new + lead * ((new - lengths[leg, j]) / period)
            lengths[leg, j] = new
    return hits


@kernel
def closure(xpos, xmat, rod_bodies, plate_bodies, plate_anchors):
    """Largest distance [m] between a strut's rod end (``xpos[rod_bodies]``, leg-major) and its ball on the
    plate (the plate body's position plus its rotation ``xmat`` times the ball's ``plate_anchors`` (6, 3)),
    over the 36 struts (`MujocoPlant.closure_residual`)."""
    worst = 0.0
    for leg in range(6):
        b = plate_bodies[leg]
        for j in range(6):
            rod = rod_bodies[6 * leg + j]
            sq = 0.0
            for c in range(3):
                ball = xpos[b, c]
                for e in range(3):
                    ball += xmat[b, 3 * c + e] * plate_anchors[j, e]
                gap = xpos[rod, c] - ball
                sq += gap * gap
            worst = max(worst, math.sqrt(sq))
    return worst
