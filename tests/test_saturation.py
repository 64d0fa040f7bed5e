"""The saturation law, eqs. (31)-(35): sigma, capacities and weights."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from qpguide import priority_saturation, sigma

task_sets = st.integers(2, 8).flatmap(
    lambda n: st.lists(
        arrays(np.float64, n, elements=st.floats(-30, 30)) | st.just(np.zeros(n)),
        min_size=1, max_size=6))


def test_sigma_is_eq_31() -> None:
    assert sigma(0.0, 1.0) == 0.0
    assert sigma(0.5, 1.0) == 1.0
    assert sigma(-0.5, 1.0) == 1.0
    assert sigma(2.0, 1.0) == 0.5
    assert sigma(-4.0, 1.0) == 0.25
    assert sigma(1.0, 1.0) == 1.0  # |x| = c: c / |x| = 1
    assert sigma(3.0, 0.0) == 0.0  # zero capacity zeroes the task


@given(st.floats(-1e3, 1e3), st.floats(0, 1e3))
def test_x_sigma_is_x_clipped(x: float, c: float) -> None:
    assert x * sigma(x, c) == pytest.approx(float(np.clip(x, -c, c)), rel=1e-12, abs=1e-300)


def _literal_law(tasks: list[np.ndarray], qmax: float) -> tuple[np.ndarray, list[float],
                                                                  list[float]]:
    """Eqs. (33)-(34) written out literally with one common bound (independent check)."""
    c = qmax
    out = np.zeros_like(tasks[0])
    ws, cs = [], []
    for q in tasks:
        n = float(np.max(np.abs(q)))
        s = sigma(n, c)
        ws.append(s)
        cs.append(c / qmax)
        out = out + q * s
        # eq. (34); ||q|| sigma(||q||, c) is min(||q||, c), written so to avoid rounding
        c = c - min(n, c)
    return out, ws, cs


@settings(max_examples=300)
@given(task_sets, st.floats(0.5, 20))
@example(tasks=[np.array([5e-324, 5e-324])], qmax=2.0)  # a subnormal task must not become 0
def test_priority_saturation_keeps_the_properties_under_eq_35(
        tasks: list[np.ndarray], qmax: float) -> None:
    res = priority_saturation(tasks, qmax)
    # eq. (35): the bound holds.
    assert np.max(np.abs(res.qdot)) <= qmax * (1 + 1e-12)
    caps = res.capacities
    # Capacities are non-negative and non-increasing.
    assert np.all(caps >= 0)
    assert np.all(np.diff(caps) <= 0)
    norms = np.array([np.max(np.abs(t)) for t in tasks])
    nonzero = norms > 0
    for h in range(len(tasks)):
        if caps[h] == 0:
            assert np.all(res.weights[h:] == 0)  # zero capacity zeroes every lower task
    # Over the non-zero tasks the weights read (1, ..., 1, s, 0, ..., 0).
    w = res.weights[nonzero]
    k = int(np.argmax(w < 1)) if np.any(w < 1) else len(w)
    assert np.all(w[:k] == 1)
    assert np.all(w[k + 1:] == 0)
    # And the result is eqs. (33)-(34) as written.
    q, ws, cs = _literal_law(tasks, qmax)
    np.testing.assert_allclose(res.qdot, q, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.weights, ws, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.capacities, cs, rtol=1e-12, atol=1e-12)


@settings(max_examples=100)
@given(task_sets, st.data())
def test_per_wheel_limits_normalise_each_wheel(tasks: list[np.ndarray], data: st.DataObject
                                               ) -> None:
    n = tasks[0].size
    qmax = data.draw(arrays(np.float64, n, elements=st.floats(0.5, 20)))
    res = priority_saturation(tasks, qmax)
    assert np.all(np.abs(res.qdot) <= qmax * (1 + 1e-12))
    # Same as the common-bound law on the normalised speeds.
    ref = priority_saturation([t / qmax for t in tasks], 1.0)
    np.testing.assert_allclose(res.qdot / qmax, ref.qdot, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(res.weights, ref.weights)


def test_priority_saturation_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="qdot_max"):
        priority_saturation([np.ones(3)], 0.0)
    with pytest.raises(ValueError, match="NaN"):
        priority_saturation([np.array([1.0, np.nan, 0.0])], 1.0)
    with pytest.raises(ValueError, match="c1"):
        priority_saturation([np.ones(3)], 1.0, c1=1.5)


def test_first_task_beyond_capacity_takes_it_all() -> None:
    res = priority_saturation([np.array([4.0, -2.0, 0.0]), np.array([1.0, 1.0, 1.0])], 2.0)
    np.testing.assert_allclose(res.qdot, [2.0, -1.0, 0.0])
    np.testing.assert_array_equal(res.weights, [0.5, 0.0])
    np.testing.assert_array_equal(res.capacities, [1.0, 0.0])
    assert res.saturated


def test_sigma_step_is_one_task_of_eqs_31_to_34() -> None:
    """(weight, capacity left, scaled): below the capacity the task enters whole and uses
    its norm; at or above it the task takes the whole capacity, exactly."""
    from qpguide.saturation import sigma_step

    assert sigma_step(0.0, 0.7) == (0.0, 0.7, False)  # a zero task uses nothing
    assert sigma_step(0.25, 1.0) == (1.0, 0.75, False)
    assert sigma_step(2.0, 0.5) == (0.25, 0.0, True)
    assert sigma_step(0.5, 0.5) == (1.0, 0.0, False)  # on the capacity: whole, none left
    assert sigma_step(0.3, 0.0) == (0.0, 0.0, True)  # no capacity: the task is stopped
    # c_2 after a task of 0.1 from c_1 = 0.3 is 0.3 - 0.1 as rounded, not recomputed
    assert sigma_step(0.1, 0.3)[1] == 0.3 - 0.1


@given(st.floats(0.0, 1e3), st.floats(0.0, 1.0))
def test_sigma_step_is_sigma_and_its_capacity(x: float, c: float) -> None:
    from qpguide.saturation import sigma_step

    w, left, scaled = sigma_step(x, c)
    assert w == sigma(x, c)
    assert x * w <= c or x * w == pytest.approx(c, rel=1e-15)  # min(x, c), eq. (34)
    assert left == (c - x if 0.0 < x < c else 0.0 if x > 0.0 else c)
    assert scaled == (x > 0.0 and w < 1.0)
