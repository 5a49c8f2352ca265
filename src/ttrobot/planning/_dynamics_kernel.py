"""Our own compiled inverse dynamics of a fixed-base chain (recursive Newton-Euler), for the torque timing's model calls.

Written here rather than calling Bullet's ``calculateInverseDynamics`` 33 times a segment: the timing asks for three
terms at each of 11 points along a straight segment (:func:`ttrobot.planning.timing._model_terms`), ~1.4 us a call
warm and ~4 us in play through pybullet, ~0.13 ms of a late plan; one compiled pass over the grid is a few
microseconds. The parameters are the ones Bullet loaded for the arm (:class:`ttrobot.planning.dynamics.ChainModel`),
so the torques agree with Bullet's to rounding (~1e-15 relative; ``tests/planning/test_dynamics.py``).

Frames: body ``k``'s link frame sits at its joint (URDF's link frame); its centre of mass at ``com[k]`` in it, its
inertia ``inertia[k]`` (principal, about the centre of mass, along the link frame's axes). A joint's point lies at
``offset[k]`` in the parent's link frame, the child's frame turned from the parent's by ``rot[k]`` then about
``axis[k]`` by the joint angle (a fixed joint: no turn, no torque). The base is fixed; gravity enters as the base
accelerating upward (``base_acc``).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def _rnea(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, out: np.ndarray, parent: np.ndarray, dof: np.ndarray,
          axis: np.ndarray, rot: np.ndarray, offset: np.ndarray, mass: np.ndarray, com: np.ndarray,
          inertia: np.ndarray, base_acc: np.ndarray, E: np.ndarray, w: np.ndarray, wd: np.ndarray, a: np.ndarray,
          f: np.ndarray, n: np.ndarray) -> None:  # pragma: no cover (compiled)
    """Joint torques of (q, qd, qdd) into ``out`` (one per ``dof`` >= 0); ``E`` .. ``n`` are scratch (bodies, 3[, 3])."""
    nb = len(parent)
    for k in range(nb):
        j = dof[k]
        # E[k]: parent link frame -> this link frame (the transpose of rot[k] then the joint's turn)
        if j >= 0:
            ang = q[j]
            c, s = math.cos(ang), math.sin(ang)
            ux, uy, uz = axis[k, 0], axis[k, 1], axis[k, 2]
            t = 1.0 - c
            # Rodrigues: the joint's rotation J (this frame in the turned parent frame)
            J00, J01, J02 = c + ux * ux * t, ux * uy * t - uz * s, ux * uz * t + uy * s
            J10, J11, J12 = uy * ux * t + uz * s, c + uy * uy * t, uy * uz * t - ux * s
            J20, J21, J22 = uz * ux * t - uy * s, uz * uy * t + ux * s, c + uz * uz * t
            for r in range(3):
                R0, R1, R2 = rot[k, r, 0], rot[k, r, 1], rot[k, r, 2]
                # (rot J)[r, :] ; E = (rot J)^T
                E[k, 0, r] = R0 * J00 + R1 * J10 + R2 * J20
                E[k, 1, r] = R0 * J01 + R1 * J11 + R2 * J21
                E[k, 2, r] = R0 * J02 + R1 * J12 + R2 * J22
            vq, aq = qd[j], qdd[j]
        else:
            for r in range(3):
                for cc in range(3):
                    E[k, cc, r] = rot[k, r, cc]
            ux = uy = uz = 0.0
            vq = aq = 0.0
        p = parent[k]
        if p < 0:
            pw0 = pw1 = pw2 = 0.0
            pd0 = pd1 = pd2 = 0.0
            pa0, pa1, pa2 = base_acc[0], base_acc[1], base_acc[2]
        else:
            pw0, pw1, pw2 = w[p, 0], w[p, 1], w[p, 2]
            pd0, pd1, pd2 = wd[p, 0], wd[p, 1], wd[p, 2]
            ox, oy, oz = offset[k, 0], offset[k, 1], offset[k, 2]
            # the joint point's acceleration in the parent frame: a_p + wd_p x o + w_p x (w_p x o)
            cx, cy, cz = pw1 * oz - pw2 * oy, pw2 * ox - pw0 * oz, pw0 * oy - pw1 * ox
            pa0 = a[p, 0] + (pd1 * oz - pd2 * oy) + (pw1 * cz - pw2 * cy)
            pa1 = a[p, 1] + (pd2 * ox - pd0 * oz) + (pw2 * cx - pw0 * cz)
            pa2 = a[p, 2] + (pd0 * oy - pd1 * ox) + (pw0 * cy - pw1 * cx)
        # into this frame
        ew0 = E[k, 0, 0] * pw0 + E[k, 0, 1] * pw1 + E[k, 0, 2] * pw2
        ew1 = E[k, 1, 0] * pw0 + E[k, 1, 1] * pw1 + E[k, 1, 2] * pw2
        ew2 = E[k, 2, 0] * pw0 + E[k, 2, 1] * pw1 + E[k, 2, 2] * pw2
        ed0 = E[k, 0, 0] * pd0 + E[k, 0, 1] * pd1 + E[k, 0, 2] * pd2
        ed1 = E[k, 1, 0] * pd0 + E[k, 1, 1] * pd1 + E[k, 1, 2] * pd2
        ed2 = E[k, 2, 0] * pd0 + E[k, 2, 1] * pd1 + E[k, 2, 2] * pd2
        a[k, 0] = E[k, 0, 0] * pa0 + E[k, 0, 1] * pa1 + E[k, 0, 2] * pa2
        a[k, 1] = E[k, 1, 0] * pa0 + E[k, 1, 1] * pa1 + E[k, 1, 2] * pa2
        a[k, 2] = E[k, 2, 0] * pa0 + E[k, 2, 1] * pa1 + E[k, 2, 2] * pa2
        # w = E w_p + u qd ; wd = E wd_p + u qdd + (E w_p) x (u qd)
        w[k, 0], w[k, 1], w[k, 2] = ew0 + ux * vq, ew1 + uy * vq, ew2 + uz * vq
        wd[k, 0] = ed0 + ux * aq + (ew1 * uz - ew2 * uy) * vq
        wd[k, 1] = ed1 + uy * aq + (ew2 * ux - ew0 * uz) * vq
        wd[k, 2] = ed2 + uz * aq + (ew0 * uy - ew1 * ux) * vq
        # the centre of mass: its acceleration, the force and the moment about it
        w0, w1, w2 = w[k, 0], w[k, 1], w[k, 2]
        d0, d1, d2 = wd[k, 0], wd[k, 1], wd[k, 2]
        c0, c1, c2 = com[k, 0], com[k, 1], com[k, 2]
        x0, x1, x2 = w1 * c2 - w2 * c1, w2 * c0 - w0 * c2, w0 * c1 - w1 * c0
        m = mass[k]
        f[k, 0] = m * (a[k, 0] + (d1 * c2 - d2 * c1) + (w1 * x2 - w2 * x1))
        f[k, 1] = m * (a[k, 1] + (d2 * c0 - d0 * c2) + (w2 * x0 - w0 * x2))
        f[k, 2] = m * (a[k, 2] + (d0 * c1 - d1 * c0) + (w0 * x1 - w1 * x0))
        I0, I1, I2 = inertia[k, 0], inertia[k, 1], inertia[k, 2]
        h0, h1, h2 = I0 * w0, I1 * w1, I2 * w2
        # N = I wd + w x (I w), then the moment about the link frame's origin: + com x F
        n[k, 0] = I0 * d0 + (w1 * h2 - w2 * h1) + (c1 * f[k, 2] - c2 * f[k, 1])
        n[k, 1] = I1 * d1 + (w2 * h0 - w0 * h2) + (c2 * f[k, 0] - c0 * f[k, 2])
        n[k, 2] = I2 * d2 + (w0 * h1 - w1 * h0) + (c0 * f[k, 1] - c1 * f[k, 0])
    for k in range(nb - 1, -1, -1):  # children before parents: each body's force and moment into its parent's
        j = dof[k]
        if j >= 0:
            out[j] = n[k, 0] * axis[k, 0] + n[k, 1] * axis[k, 1] + n[k, 2] * axis[k, 2]
        p = parent[k]
        if p < 0:
            continue
        # into the parent frame: E^T
        g0 = E[k, 0, 0] * f[k, 0] + E[k, 1, 0] * f[k, 1] + E[k, 2, 0] * f[k, 2]
        g1 = E[k, 0, 1] * f[k, 0] + E[k, 1, 1] * f[k, 1] + E[k, 2, 1] * f[k, 2]
        g2 = E[k, 0, 2] * f[k, 0] + E[k, 1, 2] * f[k, 1] + E[k, 2, 2] * f[k, 2]
        m0 = E[k, 0, 0] * n[k, 0] + E[k, 1, 0] * n[k, 1] + E[k, 2, 0] * n[k, 2]
        m1 = E[k, 0, 1] * n[k, 0] + E[k, 1, 1] * n[k, 1] + E[k, 2, 1] * n[k, 2]
        m2 = E[k, 0, 2] * n[k, 0] + E[k, 1, 2] * n[k, 1] + E[k, 2, 2] * n[k, 2]
        ox, oy, oz = offset[k, 0], offset[k, 1], offset[k, 2]
        f[p, 0] += g0
        f[p, 1] += g1
        f[p, 2] += g2
        n[p, 0] += m0 + (oy * g2 - oz * g1)
        n[p, 1] += m1 + (oz * g0 - ox * g2)
        n[p, 2] += m2 + (ox * g1 - oy * g0)


@numba.njit(cache=True)
def inverse_dynamics(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, parent: np.ndarray, dof: np.ndarray,
                     axis: np.ndarray, rot: np.ndarray, offset: np.ndarray, mass: np.ndarray, com: np.ndarray,
                     inertia: np.ndarray, base_acc: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """The joint torques (6,) of (q, qd, qdd)."""
    nb = len(parent)
    out = np.zeros(len(q))
    _rnea(q, qd, qdd, out, parent, dof, axis, rot, offset, mass, com, inertia, base_acc, np.empty((nb, 3, 3)),
          np.empty((nb, 3)), np.empty((nb, 3)), np.empty((nb, 3)), np.empty((nb, 3)), np.empty((nb, 3)))
    return out


@numba.njit(cache=True)
def segment_terms(qa: np.ndarray, dq: np.ndarray, s_grid: np.ndarray, parent: np.ndarray, dof: np.ndarray,
                  axis: np.ndarray, rot: np.ndarray, offset: np.ndarray, mass: np.ndarray, com: np.ndarray,
                  inertia: np.ndarray, base_acc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """The torque timing's ``(g, m, c)`` (G, 6) along the segment ``qa + s dq`` at ``s_grid`` (G,): at each point
    ``q = qa + s dq`` (numpy's floats: its broadcast sum), ``g = tau(q, 0, 0)``, ``m = tau(q, 0, dq) - g``,
    ``c = tau(q, dq, 0) - g``."""
    G, nj = len(s_grid), len(qa)
    Q = np.empty((G, nj))
    for i in range(G):
        for j in range(nj):
            Q[i, j] = qa[j] + s_grid[i] * dq[j]
    T = grid_terms(Q, dq, parent, dof, axis, rot, offset, mass, com, inertia, base_acc)
    g = T[:G].copy()
    m = np.empty((G, nj))
    c = np.empty((G, nj))
    for i in range(G):
        for j in range(nj):
            m[i, j] = T[G + i, j] - g[i, j]
            c[i, j] = T[2 * G + i, j] - g[i, j]
    return g, m, c


@numba.njit(cache=True)
def grid_terms(Q: np.ndarray, dq: np.ndarray, parent: np.ndarray, dof: np.ndarray, axis: np.ndarray, rot: np.ndarray,
               offset: np.ndarray, mass: np.ndarray, com: np.ndarray, inertia: np.ndarray,
               base_acc: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """(3G, 6): ``tau(q, 0, 0)`` at each row of Q (G, 6), then ``tau(q, 0, dq)``, then ``tau(q, dq, 0)``."""
    G, nj, nb = Q.shape[0], Q.shape[1], len(parent)
    out = np.empty((3 * G, nj))
    z = np.zeros(nj)
    E, w, wd = np.empty((nb, 3, 3)), np.empty((nb, 3)), np.empty((nb, 3))
    a, f, n = np.empty((nb, 3)), np.empty((nb, 3)), np.empty((nb, 3))
    for i in range(G):
        q = Q[i]
        _rnea(q, z, z, out[i], parent, dof, axis, rot, offset, mass, com, inertia, base_acc, E, w, wd, a, f, n)
        _rnea(q, z, dq, out[G + i], parent, dof, axis, rot, offset, mass, com, inertia, base_acc, E, w, wd, a, f, n)
        _rnea(q, dq, z, out[2 * G + i], parent, dof, axis, rot, offset, mass, com, inertia, base_acc, E, w, wd, a, f, n)
    return out


@numba.njit(cache=True)
def packed_rnea(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, out: np.ndarray, ints: np.ndarray,
                floats: np.ndarray, scratch: np.ndarray) -> None:  # pragma: no cover (compiled)
    """:func:`_rnea` of the packed model (``ChainModel.packed``: ``ints`` (2, nb), ``floats`` flat) into ``out`` (6,);
    ``scratch`` holds at least 24 nb + 18 floats. The same floats as :func:`inverse_dynamics` on the model's arrays.
    (``q``, ``qd``, ``qdd`` are copied into ``scratch`` first, so the pass is compiled once whether they are read-only
    or not: every caller's types are ``_rnea``'s one signature, ~3 s of compilation each otherwise.)"""
    nb = ints.shape[1]
    axis = floats[0:3 * nb].reshape((nb, 3))
    rot = floats[3 * nb:12 * nb].reshape((nb, 3, 3))
    offset = floats[12 * nb:15 * nb].reshape((nb, 3))
    mass = floats[15 * nb:16 * nb]
    com = floats[16 * nb:19 * nb].reshape((nb, 3))
    inertia = floats[19 * nb:22 * nb].reshape((nb, 3))
    base_acc = floats[22 * nb:22 * nb + 3]
    E = scratch[0:9 * nb].reshape((nb, 3, 3))
    w = scratch[9 * nb:12 * nb].reshape((nb, 3))
    wd = scratch[12 * nb:15 * nb].reshape((nb, 3))
    a = scratch[15 * nb:18 * nb].reshape((nb, 3))
    f = scratch[18 * nb:21 * nb].reshape((nb, 3))
    n = scratch[21 * nb:24 * nb].reshape((nb, 3))
    qc, qdc, qddc = scratch[24 * nb:24 * nb + 6], scratch[24 * nb + 6:24 * nb + 12], scratch[24 * nb + 12:24 * nb + 18]
    for i in range(6):
        qc[i], qdc[i], qddc[i] = q[i], qd[i], qdd[i]
    for i in range(len(out)):
        out[i] = 0.0
    _rnea(qc, qdc, qddc, out, ints[0], ints[1], axis, rot, offset, mass, com, inertia, base_acc, E, w, wd, a, f, n)
