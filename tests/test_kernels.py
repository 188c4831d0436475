"""Kernels: values, derivatives (finite differences), boundary conditions, parameter checks."""

import numpy as np
import pytest

from flesh.errors import SpecError
from flesh.kernels import make_kernel, poly_stiffness_range

FD_H = 1e-6  # central differences: O(h^2) truncation, ~1e-10 round-off relative


def kernels():
    c, e, R = 0.5, 0.1, 0.25
    kmin, kmax = poly_stiffness_range(c, e, R)
    return [
        make_kernel("poly", c=c, e=e, R=R),
        make_kernel("poly", c=c, e=e, R=R, k=kmin),
        make_kernel("poly", c=c, e=e, R=R, k=kmax),
        make_kernel("poly", c=1.0, e=0.03, R=0.2, k=20.0),
        make_kernel("wyvill", c=c, e=e, R=R),
        make_kernel("wyvill", c=0.2, e=0.05, R=0.3),
    ]


@pytest.mark.parametrize("kern", kernels(), ids=lambda k: f"{k.family}-k{k.k:.3g}")
@pytest.mark.parametrize("seed", [0, 1])
def test_derivative_matches_finite_differences(kern, seed):
    rng = np.random.default_rng(seed)
    r = np.concatenate([rng.uniform(0, kern.R, 200),
                        kern.R - rng.uniform(1e-4, 1e-2, 20) * kern.R,  # near the support edge
                        kern.e + rng.uniform(-1e-3, 1e-3, 20)])  # near the piece junction
    fd = (kern.value(r + FD_H) - kern.value(r - FD_H)) / (2 * FD_H)
    d = kern.derivative(r)
    scale = np.abs(kern.derivative(np.linspace(0, kern.R, 1001))).max()
    assert np.max(np.abs(fd - d)) <= 1e-5 * scale


@pytest.mark.parametrize("kern", kernels(), ids=lambda k: f"{k.family}-k{k.k:.3g}")
def test_isovalue_stiffness_support_and_monotone(kern):
    assert kern.value(np.array([kern.e]))[0] == pytest.approx(kern.c, abs=1e-12)
    assert -kern.derivative(np.array([kern.e]))[0] == pytest.approx(kern.k, rel=1e-12)
    r = np.linspace(0, 1.5 * kern.R, 5001)
    v = kern.value(r)
    assert np.all(v[r >= kern.R] == 0.0)
    assert np.all(np.diff(v) <= 1e-15)  # decreasing
    # C1 at R and at 0: derivative vanishes from the inside
    assert abs(kern.derivative(np.array([kern.R * (1 - 1e-9)]))[0]) < 1e-6 * kern.k
    assert kern.derivative(np.array([0.0]))[0] == 0.0


def test_poly_is_c2_at_the_junction_and_the_support_edge():
    kern = make_kernel("poly", c=0.5, e=0.1, R=0.25, k=6.0)
    h = 1e-7  # FD of the analytic derivative; the third derivative is O(1e4) here

    def second(r):
        d = kern.derivative(np.array([r + h])) - kern.derivative(np.array([r - h]))
        return d[0] / (2 * h)

    left, right = second(kern.e - 2 * h), second(kern.e + 2 * h)
    assert left == pytest.approx(right, rel=1e-3)
    assert abs(second(kern.R - 2 * h)) < 1e-3 * abs(second(kern.e))


def test_negative_argument_keeps_the_value_at_zero():
    kern = make_kernel("poly", c=0.5, e=0.1, R=0.25)
    assert kern.value(np.array([-0.05]))[0] == kern.value(np.array([0.0]))[0]


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(family="poly", e=0.1, R=0.1), ["R", "0.1"]),
        (dict(family="poly", e=0.1, R=0.05), ["R", "0.05"]),
        (dict(family="poly", e=0.1, R=0.25, k=100.0), ["k", "100", "[", "]"]),
        (dict(family="poly", e=0.1, R=0.25, k=0.1), ["k", "0.1"]),
        (dict(family="wyvill", e=0.1, R=0.25, k=3.0), ["wyvill", "k"]),
        (dict(family="gauss", e=0.1), ["family", "gauss"]),
        (dict(family="poly", e=float("nan")), ["e", "nan"]),
        (dict(family="poly", e=-1.0), ["e", "-1"]),
    ],
)
def test_bad_parameters_raise_clear_errors(kwargs, words):
    with pytest.raises(SpecError) as err:
        make_kernel(name="belly", **kwargs)
    msg = str(err.value)
    assert isinstance(err.value, ValueError)
    assert "belly" in msg
    for w in words:
        assert w in msg
