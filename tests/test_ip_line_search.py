"""The Riccati interior point's filter line search (:meth:`roloma.solve.interior._Solver.line_search`)
on a two-variable problem small enough to solve by hand: ``min -0.01 y1`` subject to the row
``c(y) = y2 - y1^2 = 0``, from ``y = (0, 0.001)``, with the Hessian ``diag(0.01, 1)`` (``y1`` weakly
curved). The Newton step ``(1, -0.001)`` (a KKT solve with numpy) lowers the objective, but its
trial point ``(1, 0)`` violates the row by 1, a thousand times the start's 0.001, and a filter
entry ``(0.5, -0.02)`` rejects it: the case IPOPT's second-order correction is for."""

from __future__ import annotations

from types import MethodType, SimpleNamespace

import numpy as np
import pytest

from roloma.solve.interior import IPSettings, _Solver

H = np.diag([0.01, 1.0])
GRAD = np.array([-0.01, 0.0])
Y0 = np.array([0.0, 0.001])


def _rows(y: np.ndarray) -> np.ndarray:
    return np.array([y[1] - y[0] ** 2])


def _jacobian(y: np.ndarray) -> np.ndarray:
    return np.array([[-2.0 * y[0], 1.0]])


def _kkt_step(grad: np.ndarray, c: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``[H J'; J 0] [dy; lam] = -[grad; c]`` at ``y`` (the Newton system without bounds)."""
    J = _jacobian(y)
    K = np.block([[H, J.T], [J, np.zeros((1, 1))]])
    sol = np.linalg.solve(K, -np.concatenate([grad, c]))
    return sol[:2], sol[2:]


#: The filter entry (violation, barrier objective) that rejects the full step's trial point.
ENTRY = (0.5, -0.02)


def _line_search(max_soc: int) -> tuple[float, np.ndarray, list]:
    """The line search's accepted step and point from ``Y0`` along the Newton step, and the
    filter after it."""
    S = IPSettings(max_soc=max_soc)
    targets = np.zeros(1)
    R = SimpleNamespace(targets=targets, ineq_rows=np.zeros(0, dtype=int),
                        theta=lambda g, s: float(np.sum(np.abs(g - targets))))
    ev = SimpleNamespace(g=_rows, f=lambda y: float(GRAD @ y))

    def solve(rhs, lam):  # noqa: ANN001, ANN202 - the Newton system at Y0, right-hand side rhs
        dy, lam_plus = _kkt_step(rhs.grad, rhs.g - targets, Y0)
        return dy, np.zeros(0), lam_plus

    sv = SimpleNamespace(S=S, R=R, ev=ev, filter=[ENTRY], phi=lambda f, y, s, mu: f,
                         bound_steps=lambda it, dy, ds, mu, tau: (1.0, (), 1.0))
    sv._soc = MethodType(_Solver._soc, sv)
    sv.augment_filter = MethodType(_Solver.augment_filter, sv)
    it = SimpleNamespace(y=Y0.copy(), s=np.zeros(0), lam=np.zeros(1))
    rhs = SimpleNamespace(grad=GRAD, dphi_s=np.zeros(0), r_I=np.zeros(0), g=_rows(Y0))
    dy, _ = _kkt_step(GRAD, _rows(Y0), Y0)
    assert dy == pytest.approx([1.0, -0.001])  # long in the weakly curved y1
    theta0 = 0.001
    found = _Solver.line_search(sv, it, SimpleNamespace(solve=solve), rhs, dy, np.zeros(0), 1.0,
                                ev.f(Y0), _rows(Y0), 0.0, 0.99, (1e-4, 1e4 * max(1.0, theta0)))
    assert found is not None
    alpha, y, _, f, f_type = found
    assert not f_type  # the violation is above theta_min: the start enters the filter
    assert f == pytest.approx(ev.f(y))
    return alpha, y, sv.filter


def test_a_rejected_full_step_is_corrected_back_to_the_row() -> None:
    """The rejected full step is re-solved with the rows' residuals accumulated, ``alpha c(y0) +
    c(y0 + d) = 0.001 - 1``: the corrected step ``(1, 0.999)`` lands on the row (``y = (1, 1)``,
    ``c = 0``) at the full step's objective; the start joins the filter with IPOPT's margins."""
    alpha, y, filt = _line_search(max_soc=4)
    assert alpha == 1.0
    assert y == pytest.approx([1.0, 1.0], abs=1e-12)
    assert abs(_rows(y)[0]) < 1e-12
    assert filt == [ENTRY, pytest.approx(((1 - 1e-5) * 0.001, -1e-8 * 0.001))]


def test_without_corrections_the_step_is_halved_until_the_filter_accepts_it() -> None:
    """``max_soc = 0``: the half step ``(0.5, 0.0005)`` violates the row by 0.2495, below the
    entry's 0.5, and lowers the objective by 0.005: accepted."""
    alpha, y, filt = _line_search(max_soc=0)
    assert alpha == 0.5
    assert y == pytest.approx([0.5, 0.0005])
    assert abs(_rows(y)[0]) == pytest.approx(0.2495)
    assert len(filt) == 2
