"""Finite-element Euler-Bernoulli model of a planar 1- or 2-link arm linearised at rest.

Independent of flexarm (plain numbers in, frequencies out).  Each link is a chain of
Hermite-cubic beam elements (consistent mass, no rotary inertia, no axial compliance: the
links are inextensible, as in the assumed-modes model).  Hubs and the payload are lumped
masses and rotary inertias.  Small motion about the configuration θ = (θ_1, θ_2), δ = 0,
in each link's own frame (x along the link, t(x) the transverse displacement *including*
the rigid motion of the link)::

    link 1:  t_1(0) = 0,   t_1'(0) = rotation of hub 1 (free joint) or 0 (locked joint)
    joint 2: displacement (0, t_1(l_1)) in link 1's frame, rotation ψ = t_1'(l_1);
             in link 2's frame that is axial a = sin θ_2 t_1(l_1), transverse cos θ_2 t_1(l_1)
    link 2:  t_2(0) = cos θ_2 t_1(l_1),  t_2'(0) = ψ (locked joint) or free (free joint);
             link 2 and the payload also translate rigidly along link 2 by a.

Kinetic energy: consistent FE mass of t_1, t_2; hub 2 mass m_h2 on t_1(l_1) (it moves by
|(0, t_1(l_1))|); J_h1 on t_1'(0); J_h2 on t_2'(0) (hub 2 rotates with link 2's root frame);
(m_link2 + m_p) sin²θ_2 on t_1(l_1) (the rigid axial translation of link 2); payload m_p
on t_n(l_n) and J_p on t_n'(l_n).  Hub 1's mass sits at the fixed base and does not move.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg


@dataclass(frozen=True)
class Link:
    length: float
    rho: float
    EI: float
    hub_mass: float = 0.0
    hub_inertia: float = 0.0


def element_matrices(h: float, rho: float, EI: float) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and consistent mass of a Hermite-cubic EB element, DOFs (t0, t0', t1, t1')."""
    k = (
        EI
        / h**3
        * np.array(
            [
                [12, 6 * h, -12, 6 * h],
                [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                [-12, -6 * h, 12, -6 * h],
                [6 * h, 2 * h * h, -6 * h, 4 * h * h],
            ]
        )
    )
    m = (
        rho
        * h
        / 420.0
        * np.array(
            [
                [156, 22 * h, 54, -13 * h],
                [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                [54, 13 * h, 156, -22 * h],
                [-13 * h, -3 * h * h, -22 * h, 4 * h * h],
            ]
        )
    )
    return k, m


def beam_matrices(link: Link, n_el: int) -> tuple[np.ndarray, np.ndarray]:
    """Assembled K, M of one link, local DOFs (t_0, t_0', ..., t_E, t_E'), uniform mesh."""
    nd = 2 * (n_el + 1)
    K = np.zeros((nd, nd))
    M = np.zeros((nd, nd))
    k, m = element_matrices(link.length / n_el, link.rho, link.EI)
    for e in range(n_el):
        s = slice(2 * e, 2 * e + 4)
        K[s, s] += k
        M[s, s] += m
    return K, M


def arm_matrices(
    links,
    payload_mass: float,
    payload_inertia: float,
    theta2: float = 0.0,
    joints: str = "locked",
    n_el: int = 48,
):
    """Global K, M of the linearised arm (see the module docstring); returns (K, M, n_rigid)."""
    if joints not in ("locked", "free"):
        raise ValueError(f"joints must be 'locked' or 'free', got {joints!r}")
    links = [lk if isinstance(lk, Link) else Link(**lk) for lk in links]
    if len(links) not in (1, 2):
        raise ValueError("fe_beam supports 1 or 2 links")
    free = joints == "free"
    nl = 2 * (n_el + 1)  # local DOFs of a link: (t_k, t_k') at nodes k = 0..E
    # Global DOFs, numbered in this order: link 1 nodes 1..E, t_1'(0) if free; link 2 nodes
    # 1..E, t_2'(0) if free.  maps[i] lists, for local DOF k of link i, (global, coefficient).
    maps = []
    idx = 0
    for i in range(len(links)):
        mp = {k: [(idx + k - 2, 1.0)] for k in range(2, nl)}
        idx += nl - 2
        if free:
            mp[1] = [(idx, 1.0)]
            idx += 1
        if i == 1:  # joint 2: t_2(0) = cos θ_2 t_1(l_1); locked: t_2'(0) = t_1'(l_1)
            (tip_t, _), (tip_r, _) = maps[0][nl - 2][0], maps[0][nl - 1][0]
            mp[0] = [(tip_t, np.cos(theta2))]
            if not free:
                mp[1] = [(tip_r, 1.0)]
        maps.append(mp)
    n_glob = idx
    T = []  # per link: the (nl, n_glob) map from global to local DOFs
    for mp in maps:
        Ti = np.zeros((nl, n_glob))
        for k, entries in mp.items():
            for g, c in entries:
                Ti[k, g] += c
        T.append(Ti)
    K = np.zeros((n_glob, n_glob))
    M = np.zeros((n_glob, n_glob))
    for lk, Ti in zip(links, T, strict=True):
        Kl, Ml = beam_matrices(lk, n_el)
        K += Ti.T @ Kl @ Ti
        M += Ti.T @ Ml @ Ti

    def lump(Ti, local, value):
        r = Ti[local]
        M[:, :] += value * np.outer(r, r)

    lump(T[0], 1, links[0].hub_inertia)  # zero row when locked
    if len(links) == 2:
        l2 = links[1]
        lump(T[0], nl - 2, l2.hub_mass)
        lump(T[0], nl - 2, (l2.rho * l2.length + payload_mass) * np.sin(theta2) ** 2)
        lump(T[1], 1, l2.hub_inertia)
    lump(T[-1], nl - 2, payload_mass)
    lump(T[-1], nl - 1, payload_inertia)
    n_rigid = len(links) if free else 0
    return K, M, n_rigid


def natural_frequencies(links, payload_mass, payload_inertia, theta2=0.0, joints="locked", n_el=48):
    """Flexible natural frequencies (Hz), ascending; the rigid-body modes (free joints) dropped."""
    K, M, n_rigid = arm_matrices(links, payload_mass, payload_inertia, theta2, joints, n_el)
    # Solve the flexibility form M x = μ (K + σM) x, μ = 1/(ω² + σ): its largest μ (the lowest
    # modes) are computed to a relative accuracy of a few eps, whereas eigh(K, M) loses
    # eps·cond(K) ~ 1e-7 on them with fine meshes.  σ = 1 rad²/s² (below every flexible ω²
    # here) makes K + σM definite when the joints are free; σ = 0 when they are locked.
    sigma = 1.0 if n_rigid else 0.0
    mu = scipy.linalg.eigh(M, K + sigma * M, eigvals_only=True)[::-1]
    w2 = 1.0 / mu - sigma
    return np.sqrt(np.clip(w2[n_rigid:], 0.0, None)) / (2.0 * np.pi)


def richardson_frequencies(
    links, payload_mass, payload_inertia, theta2=0.0, joints="locked", n_el=24, count=6
):
    """Frequencies extrapolated from n_el and 2 n_el elements (error ∝ h⁴), and an error bound.

    Returns (f, err): f the extrapolated first ``count`` frequencies (Hz), err the size of the
    extrapolation correction (a conservative bound on the error of the finer mesh, hence on f).
    """
    f1 = natural_frequencies(links, payload_mass, payload_inertia, theta2, joints, n_el)[:count]
    f2 = natural_frequencies(links, payload_mass, payload_inertia, theta2, joints, 2 * n_el)[:count]
    corr = (f2 - f1) / 15.0
    return f2 + corr, np.abs(corr)
