"""Seed 003 (S. Manna): the textbook levitator of Table I at h0 = 0.5 m."""

import numpy as np
import pytest

from maglab.linear import (
    analyze,
    controllability_matrix,
    equilibrium,
    is_controllable,
    is_observable,
    is_stabilizable,
    linearize,
    observability_matrix,
)
from maglab.linear.analysis import matrix_rank
from maglab.plants import get_plant


@pytest.fixture(scope="module")
def model():
    plant = get_plant("manna")
    return linearize(plant, equilibrium(plant, y=0.5))


def test_eq7_operating_point():
    plant = get_plant("manna")
    op = equilibrium(plant, y=0.5)
    i0 = np.sqrt(1.0 * 9.8 * 0.5)  # eq. (7): i = sqrt(M g h0)
    np.testing.assert_allclose(op.x, [i0, 0.5, 0.0])
    np.testing.assert_allclose(op.u, [5.0 * i0])  # u_eq = R sqrt(M g h0)


def test_eq8_eq9_state_matrices(model):
    g, M, h0, R, L = 9.8, 1.0, 0.5, 5.0, 0.1
    A = [[-R / L, 0, 0], [0, 0, 1], [-2 * np.sqrt(g / (M * h0)), g / h0, 0]]
    np.testing.assert_allclose(model.A, A, rtol=1e-12)
    np.testing.assert_allclose(model.B.ravel(), [1 / L, 0, 0])
    np.testing.assert_allclose(model.C, [[0, 1, 0]])  # eq. (10)


def test_section3A_eigenvalues(model):
    # "lambda1 = 4.4272, lambda2 = -4.4272, lambda3 = -50"
    np.testing.assert_allclose(np.sort(model.poles().real), [-50, -4.4272, 4.4272], atol=1e-4)


def test_eq19_transfer_function(model):
    num, den = analyze(model).transfer_function
    np.testing.assert_allclose(num, [-88.54], rtol=1e-3)
    np.testing.assert_allclose(den, [1, 50, -19.6, -980], rtol=1e-3)


def test_sections3B_to_3D_structure(model):
    assert matrix_rank(controllability_matrix(model)) == 3  # eq. (14): rank(C) = 3
    assert is_controllable(model) and is_stabilizable(model)
    assert matrix_rank(observability_matrix(model)) == 3  # eq. (15): rank(O) = 3
    assert is_observable(model)


def test_section3D_current_output_is_unobservable():
    # "if the output was chosen to be the coil current, C = [1 0 0], rank(O) = 1"
    plant = get_plant("manna")
    m = linearize(plant, equilibrium(plant, y=0.5), outputs=("i",))
    assert matrix_rank(observability_matrix(m)) == 1
    assert not is_observable(m)


def test_eq13_state_transition_matrix_residues(model):
    """Eq. (13) writes e^{At} as residue matrices times e^{-50t}, e^{-4.427t}, e^{4.427t}.

    The exact residues of the +-lambda modes (lambda = sqrt(g/h0) = 4.4272) on the rows y, y'
    are [0.5, +-1/(2 lambda)] and [+-lambda/2, 0.5]: the seed's printed magnitudes 0.5, 0.1129
    and 2.213 are all there, but in permuted places (extraction). The seed also prints non-zero
    entries -0.0035, 0.1785 on the current row of the e^{-50t} term, whereas the current is
    decoupled (row 1 of A is [-R/L, 0, 0]) so that row is exactly [1, 0, 0]: recorded here.
    """
    lam = np.sqrt(9.8 / 0.5)
    w, V = np.linalg.eig(model.A)
    Vinv = np.linalg.inv(V)

    def residue(target):
        k = int(np.argmin(np.abs(w - target)))
        return np.outer(V[:, k], Vinv[k, :]).real

    plus, minus, fast = residue(lam), residue(-lam), residue(-50.0)
    np.testing.assert_allclose(plus[1:, 1:], [[0.5, 1 / (2 * lam)], [lam / 2, 0.5]], atol=1e-9)
    np.testing.assert_allclose(minus[1:, 1:], [[0.5, -1 / (2 * lam)], [-lam / 2, 0.5]], atol=1e-9)
    for printed, exact in ((0.5, 0.5), (0.1129, 1 / (2 * lam)), (2.213, lam / 2)):
        assert printed == pytest.approx(exact, rel=1e-3)  # magnitudes agree to print precision
    np.testing.assert_allclose(fast[0], [1.0, 0.0, 0.0], atol=1e-12)  # seed prints -0.0035, 0.1785
    np.testing.assert_allclose(plus + minus + fast, np.eye(3), atol=1e-9)  # e^{A 0} = I
