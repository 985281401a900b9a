"""Preallocated work arrays shared by the compiled kernels (no allocation in the hot loop)."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Scratch(NamedTuple):
    """Named work buffers; their contents are meaningless between kernel calls."""

    M: np.ndarray       # n x n, true inertia (plant side)
    Mh: np.ndarray      # n x n, estimated inertia M_hat
    Mx: np.ndarray      # n x n, inertia inside K of eq. (33)
    MJ: np.ndarray      # n x n, M_hat + J
    L: np.ndarray       # n x n, Cholesky factor
    Y: np.ndarray       # n x n_par, regressor
    # plant-side vectors
    pa: np.ndarray
    pb: np.ndarray
    pc: np.ndarray
    pd: np.ndarray
    # law-side vectors
    de: np.ndarray      # e' (filtered or measured)
    qdh: np.ndarray     # link velocity used by the law
    qr_d: np.ndarray    # q_r'
    qr_dd: np.ndarray   # q_r''
    alpha: np.ndarray   # acceleration argument of Y
    Cqr: np.ndarray     # C_hat q_r'
    Gh: np.ndarray      # G_hat
    CqG: np.ndarray     # C_hat q' + G_hat
    deta: np.ndarray    # eta'
    w1: np.ndarray
    w2: np.ndarray
    ftmp: np.ndarray    # 3-vector f of eq. (23)
    # loop-side vectors
    qdes: np.ndarray    # reference q_d, q_d', q_d''
    qdes_d: np.ndarray
    qdes_dd: np.ndarray
    tau_d: np.ndarray   # disturbance torque on the links
    u: np.ndarray       # control torque
    nanvec: np.ndarray  # NaN velocities handed to output-feedback laws


def make_scratch(n: int, n_par: int) -> Scratch:
    """Allocate a Scratch for an n-joint robot with n_par identifiable parameters."""
    mats = {k: np.zeros((n, n)) for k in ("M", "Mh", "Mx", "MJ", "L")}
    vec_names = [f for f in Scratch._fields if f not in mats and f not in ("Y", "ftmp", "nanvec")]
    vecs = {k: np.zeros(n) for k in vec_names}
    return Scratch(Y=np.zeros((n, n_par)), ftmp=np.zeros(3), nanvec=np.full(n, np.nan), **mats, **vecs)
