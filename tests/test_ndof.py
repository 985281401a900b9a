"""n-DOF rigid-body kernels (models/ndof.py) against Pinocchio, the two-link closed form and their own properties.

Pinocchio is the oracle: at random states on every packaged robot, M (crba),
C beta (computeCoriolisMatrix), G (computeGeneralizedGravity), inverse
dynamics (rnea) and the regressor (computeJointTorqueRegressor, beta = q')
agree to 1e-10.  Skipped without the optional extra ``flexjoint[robots]``.
"""
from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from flexjoint._jit import call_literal                                                     # noqa: E402
from flexjoint.models import ndof                                                           # noqa: E402
from flexjoint.models.base_params import base_parameters                                   # noqa: E402
from flexjoint.models.robots import (PANDA_FINGERS, THREE_LINK_URDF, TWO_LINK_URDF, panda_urdf,  # noqa: E402
                                     three_link_urdf, two_link_urdf)
from flexjoint.models.two_link import two_link                                             # noqa: E402
from flexjoint.models.urdf import ArmModel, load_urdf, pinocchio_model                      # noqa: E402

TOL = 1e-10
N_STATES = 10


def _panda_path():
    try:
        return panda_urdf()
    except ImportError as exc:
        pytest.skip(str(exc))


ROBOTS = {
    "two-link": lambda: (TWO_LINK_URDF, ()),
    "three-link": lambda: (THREE_LINK_URDF, ()),
    "panda": lambda: (_panda_path(), PANDA_FINGERS),
}


def _random_tree():
    """A 6-joint tree with two branches, every kind of revolute joint, random placements and inertias."""
    pin.seed(11)
    model = pin.Model()
    kinds = [pin.JointModelRX(), pin.JointModelRY(), pin.JointModelRZ(),
             pin.JointModelRevoluteUnaligned(np.array([0.48, -0.6, 0.64])), pin.JointModelRZ(),
             pin.JointModelRevoluteUnaligned(np.array([0.0, 0.6, -0.8]))]
    parents = [0, 1, 2, 2, 1, 5]                      # joints 3 and 4 both hang off joint 2; 5 off joint 1
    for j, (kind, par) in enumerate(zip(kinds, parents), 1):
        jid = model.addJoint(par, kind, pin.SE3.Random(), f"j{j}")
        model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
    return model


@pytest.fixture(scope="module", params=[*ROBOTS, "random-tree"])
def robot(request):
    if request.param == "random-tree":
        model = _random_tree()
        return ArmModel.from_pinocchio(model, "random-tree"), model, model.createData()
    path, locked = ROBOTS[request.param]()
    model = pinocchio_model(path, locked)
    return ArmModel.from_pinocchio(model, request.param), model, model.createData()


def _states(n, k=N_STATES, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(k):
        yield (rng.uniform(-np.pi, np.pi, n), 2.0 * rng.standard_normal(n), 2.0 * rng.standard_normal(n),
               2.0 * rng.standard_normal(n))


def _rel(a, b):
    """max |a - b| relative to max(1, max |b|)."""
    return float(np.max(np.abs(a - b))) / max(1.0, float(np.max(np.abs(b))))


def test_against_pinocchio(robot):
    arm, model, data = robot
    assert arm.n == model.nv
    for q, qd, beta, alpha in _states(arm.n):
        Mp = pin.crba(model, data, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T                    # crba fills the upper triangle
        Cp = pin.computeCoriolisMatrix(model, data, q, qd).copy()
        Gp = pin.computeGeneralizedGravity(model, data, q).copy()
        assert _rel(arm.M(q), Mp) < TOL
        assert _rel(arm.Cv(q, qd, beta), Cp @ beta) < TOL
        assert _rel(arm.CvG(q, qd, beta), Cp @ beta + Gp) < TOL
        assert _rel(arm.C(q, qd), Cp) < TOL
        assert _rel(arm.G(q), Gp) < TOL
        assert _rel(arm.inverse_dynamics(q, qd, alpha), pin.rnea(model, data, q, qd, alpha)) < TOL
        Yp = pin.computeJointTorqueRegressor(model, data, q, qd, alpha)
        assert _rel(arm.Y(q, qd, qd, alpha), Yp) < TOL
        # the parameter order is Pinocchio's: its own regressor times our pi is its rnea
        assert _rel(Yp @ arm.P, pin.rnea(model, data, q, qd, alpha)) < TOL


def test_slotine_li_regressor_with_beta_not_qd(robot):
    arm, model, data = robot
    for q, qd, beta, alpha in _states(arm.n, seed=1):
        Mp = pin.crba(model, data, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        rhs = Mp @ alpha + pin.computeCoriolisMatrix(model, data, q, qd) @ beta + \
            pin.computeGeneralizedGravity(model, data, q)
        assert _rel(arm.Y(q, qd, beta, alpha) @ arm.P, rhs) < TOL
        assert _rel(arm.slotine_li(q, qd, beta, alpha), rhs) < TOL
        # linear in pi: the estimate's M alpha + C beta + G is Y pi_hat
        pi_hat = arm.P * (1.0 + 0.3 * np.sin(np.arange(arm.n_par)))
        assert _rel(arm.Y(q, qd, beta, alpha) @ pi_hat, arm.slotine_li(q, qd, beta, alpha, P=pi_hat)) < TOL


def _dM_dq(model, data, q):
    """Pinocchio's exact dM/dq_k (from the RNEA derivatives at v = 0): D[k] = dM/dq_k."""
    n = model.nv
    z = np.zeros(n)
    pin.computeRNEADerivatives(model, data, q, z, z)
    dG = data.dtau_dq.copy()
    D = np.zeros((n, n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        pin.computeRNEADerivatives(model, data, q, z, e)
        D[:, :, j] = (data.dtau_dq - dG).T                      # d(M e_j)/dq_k -> D[k, :, j]
    return D


def test_coriolis_is_the_christoffel_one_and_property2(robot):
    """Pinocchio's C, ours and the Christoffel-symbol C agree; C(q, x) y = C(q, y) x; M' - 2C is skew."""
    arm, model, data = robot
    for q, qd, beta, _ in _states(arm.n, k=4, seed=2):
        D = _dM_dq(model, data, q)
        # Gamma[k, j, i] = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k), C_kj = sum_i Gamma_kji q'_i
        Gam = 0.5 * (np.einsum("ikj->kji", D) + np.einsum("jki->kji", D) - np.einsum("kij->kji", D))
        C_chr = np.einsum("kji,i->kj", Gam, qd)
        C = arm.C(q, qd)
        assert _rel(C, C_chr) < TOL
        assert _rel(pin.computeCoriolisMatrix(model, data, q, qd), C_chr) < TOL
        assert _rel(arm.Cv(q, qd, beta), arm.Cv(q, beta, qd)) < TOL
        Mdot = np.einsum("kij,k->ij", D, qd)
        N = Mdot - 2.0 * C
        assert _rel(N + N.T, np.zeros_like(N)) < TOL


def test_two_link_urdf_is_the_closed_form():
    arm = load_urdf(TWO_LINK_URDF)
    rigid = two_link()
    for q, qd, beta, alpha in _states(2, k=20, seed=3):
        assert np.max(np.abs(arm.M(q) - rigid.M(q))) < 1e-12
        assert np.max(np.abs(arm.Cv(q, qd, qd) - rigid.Cv(q, qd, qd))) < 1e-12
        assert np.max(np.abs(arm.C(q, qd) - rigid.C(q, qd))) < 1e-12
        assert np.max(np.abs(arm.G(q) - rigid.G(q))) < 1e-12
        # the closed form's 5-parameter regressor and ours give the same M alpha + C beta + G
        assert np.max(np.abs(arm.Y(q, qd, beta, alpha) @ arm.P - rigid.Y(q, qd, beta, alpha) @ rigid.P)) < 1e-12


def test_packaged_urdfs_are_what_the_generators_write():
    assert TWO_LINK_URDF.read_text() == two_link_urdf()
    assert THREE_LINK_URDF.read_text() == three_link_urdf()


@pytest.mark.parametrize("name,rank", [("two-link", 6), ("three-link", 9), ("panda", 43)])
def test_base_parameters_reproduce_Y_pi(name, rank):
    path, locked = ROBOTS[name]()
    arm = load_urdf(path, locked)
    bp = base_parameters(arm, seed=0)
    assert bp.rank == rank and bp.K.shape == (rank, arm.n_par)
    pib = bp.reduce(arm.P)
    for q, qd, beta, alpha in _states(arm.n, seed=4):
        Y = arm.Y(q, qd, beta, alpha)
        assert _rel(bp.regressor(Y) @ pib, Y @ arm.P) < TOL
    other = base_parameters(arm, seed=7)                 # other samples: the pivots may pick other
    assert other.rank == rank                            # columns of a regrouped set, never another rank
    Y = arm.Y(q, qd, beta, alpha)
    assert _rel(other.regressor(Y) @ other.reduce(arm.P), Y @ arm.P) < TOL


def test_literal_n_and_stride_give_the_same_numbers():
    """Compiled for a literal n (as the engines will) and with the lanes' stride S = 2: the same results."""
    arm = load_urdf(THREE_LINK_URDF)
    n, S = arm.n, 2
    mc, P = arm.mc(), arm.P
    q, qd, beta, alpha = next(_states(n, seed=5))

    def strided(x, lane=1):                          # entry k of lane ``lane`` at lane + k S
        out = np.full(S * len(x), np.nan)
        out[lane::S] = x
        return out

    tr = np.zeros(S * ndof.ndof_trig_size(n))
    wk = np.zeros(S * ndof.ndof_work_size(n))
    call_literal(ndof.ndof_trig, (n, strided(mc), 1, strided(q), 1, tr, 1, S), (0, 7))
    Y = np.zeros(S * n * 10 * n)
    call_literal(ndof.ndof_Y, (n, strided(mc), 1, tr, 1, strided(qd), 1, strided(beta), 1, strided(alpha), 1,
                               Y, 1, wk, 1, S), (0, 15))
    assert np.array_equal(Y[1::S].reshape(n, 10 * n), arm.Y(q, qd, beta, alpha))
    M = np.zeros(S * n * n)
    call_literal(ndof.ndof_M, (n, strided(P), 1, strided(mc), 1, tr, 1, M, 1, wk, 1, S), (0, 11))
    assert np.allclose(M[1::S].reshape(n, n), arm.M(q), rtol=0, atol=1e-14)


def test_refuses_other_joints_and_unknown_locks(tmp_path):
    urdf = tmp_path / "slider.urdf"
    urdf.write_text(
        '<?xml version="1.0"?>\n<robot name="slider">\n  <link name="base"/>\n'
        '  <joint name="rail" type="prismatic"><parent link="base"/><child link="cart"/>'
        '<axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>\n'
        '  <link name="cart"><inertial><mass value="1"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>\n'
        '  <joint name="spin" type="continuous"><parent link="cart"/><child link="wheel"/>'
        '<axis xyz="0 0 1"/></joint>\n'
        '  <link name="wheel"><inertial><mass value="1"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>\n</robot>\n')
    with pytest.raises(ValueError, match="'rail'") as e:
        load_urdf(urdf)
    assert "\n" not in str(e.value)
    wheel = load_urdf(urdf, locked=("rail",))              # a continuous joint: an unbounded revolute one
    assert wheel.n == 1 and wheel.joint_names == ("spin",) and (wheel.lower, wheel.upper) == ((-np.inf,), (np.inf,))
    with pytest.raises(ValueError, match="no joint named 'nope'"):
        load_urdf(urdf, locked=("nope",))
