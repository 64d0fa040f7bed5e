"""The closed-form laws' per-run functions: compiled and plain Python give the same bits,
the bound holds on every wheel, and the compiled cache is keyed by what was compiled.

Each law's arithmetic is one function (:mod:`qpguide.guidance.workspace`); the
controllers run it compiled by numba, and it stays a plain Python function.
Running both on the same inputs checks numba's compilation (no fused
multiply-add, IEEE division, the C library's functions) independently of any
simulation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from factories import robots, volksbot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qpguide import saturation
from qpguide.guidance.baselines import clip_command, scale_command, unsaturated_command
from qpguide.guidance.batch import law_command, run_command
from qpguide.guidance.exact import exact_command
from qpguide.guidance.sigma_law import sigma_command
from qpguide.guidance.workspace import ROW_CAPACITIES, ROW_Q, ROW_WEIGHTS, workspace
from qpguide.util import jit
from qpguide.util.jit import compiled, digest, kernel, specialise

LAWS = {"unsaturated": unsaturated_command, "clip": clip_command, "scale": scale_command,
        "sigma": sigma_command, "exact": exact_command}
BOUNDED = ("clip", "scale", "sigma", "exact")

terms = st.lists(st.floats(-50.0, 50.0) | st.sampled_from([0.0, -0.0, 1e-14, 1e-300]),
                 min_size=6, max_size=6)


def _rows(ws: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return ws[ROW_Q, :n].copy(), ws[ROW_WEIGHTS, :4].copy(), ws[ROW_CAPACITIES, :4].copy()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=robots(), law=st.sampled_from(sorted(LAWS)), position_first=st.booleans(),
       c1=st.floats(0.05, 1.0), t=terms)
def test_compiled_and_plain_python_agree_bit_for_bit(robot, law, position_first, c1,
                                                     t) -> None:
    qmax = np.asarray(robot.qdot_max, dtype=float)
    J = np.ascontiguousarray(robot.J, dtype=float)
    ws_plain, ja_inf = workspace(J, qmax)
    ws_compiled = ws_plain.copy()
    fn = LAWS[law]
    n = robot.n_wheels
    plain = fn(ws_plain, n, ja_inf, position_first, c1, *t)
    done = compiled(fn)(ws_compiled, n, ja_inf, position_first, c1, *t)
    assert tuple(bool(f) for f in plain) == tuple(bool(f) for f in done)
    for a, b in zip(_rows(ws_plain, n), _rows(ws_compiled, n), strict=True):
        assert np.array_equal(a, b, equal_nan=True)
        assert np.array_equal(np.signbit(a), np.signbit(b))  # the same bits, zeros too


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=robots(), law=st.sampled_from(BOUNDED), position_first=st.booleans(),
       c1=st.floats(0.05, 1.0), t=terms)
def test_no_wheel_ever_exceeds_its_limit(robot, law, position_first, c1, t) -> None:
    """eq. (35) for sigma and exact, and the baselines' own bound: bit for bit, with
    weights in [0, 1] (or NaN for clip) and capacities in [0, c1]."""
    qmax = np.asarray(robot.qdot_max, dtype=float)
    ws, ja_inf = workspace(np.ascontiguousarray(robot.J, dtype=float), qmax)
    n = robot.n_wheels
    saturated, finite = compiled(LAWS[law])(ws, n, ja_inf, position_first, c1, *t)
    assert finite
    q, w, caps = _rows(ws, n)
    assert np.all(np.abs(q) <= qmax)
    if law in ("sigma", "exact"):
        assert np.all((w >= 0.0) & (w <= 1.0))
        assert np.all((caps >= 0.0) & (caps <= c1))
        assert caps[0] == c1
        if not saturated:  # nothing scaled: every non-idle task enters whole
            assert np.all((w == 1.0) | (w == 0.0))


def test_the_paper_start_by_hand() -> None:
    """sigma on the Volksbot from a far start: the first task takes the whole capacity
    (eq. (34): it is scaled, so c_2 = 0 exactly), and the fastest wheel sits on its limit."""
    robot = volksbot()
    qmax = np.asarray(robot.qdot_max, dtype=float)
    ws, ja_inf = workspace(np.ascontiguousarray(robot.J, dtype=float), qmax)
    # rdot_d = 0, Kr e_r = (40, 0) m/s in the body frame, no heading task
    saturated, finite = sigma_command(ws, 3, ja_inf, True, 1.0, 0.0, 0.0, 40.0, 0.0, 0.0, 0.0)
    q, w, caps = _rows(ws, 3)
    assert saturated and finite
    assert w[0] == 0.0 and 0.0 < w[1] < 1.0 and w[2] == w[3] == 0.0
    assert caps.tolist() == [1.0, 1.0, 0.0, 0.0]
    assert np.all(np.abs(q) <= qmax)
    assert np.max(np.abs(q) / qmax) == pytest.approx(1.0, rel=0.0, abs=4.5e-16)


def test_the_generic_kernels_run_the_law_they_are_bound_to() -> None:
    """run_command calls law_command, which stands for no law until specialised."""
    robot = volksbot()
    ws, ja_inf = workspace(np.ascontiguousarray(robot.J, dtype=float),
                           np.asarray(robot.qdot_max, dtype=float))
    # pose (2, 0.5, 0.1), reference (0.2, 0, 0.1, 0, 0.3, 0.05), Kr = 2, Kphi = 2, c1 = 1
    args = (ws, 3, ja_inf, True, 2.0, 0.5, 0.1, 0.2, 0.0, 0.1, 0.0, 0.3, 0.05, 2.0, 0.0, 2.0,
            2.0, 1.0)
    with pytest.raises(NotImplementedError):
        run_command(*args)
    bound = specialise(run_command, law_command=sigma_command)
    assert specialise(run_command, law_command=sigma_command) is bound  # made once
    assert jit.is_kernel(bound) and bound is not run_command
    plain = bound(*args)
    q_plain = ws[ROW_Q, :3].copy()
    assert compiled(bound)(*args) == plain
    assert np.array_equal(ws[ROW_Q, :3], q_plain)
    assert run_command.__globals__["law_command"] is law_command  # the original unchanged


def test_the_cache_key_holds_everything_compiled(monkeypatch) -> None:
    """numba keys a cached function by its closure: the compiled entry's closure holds the
    digest of the kernels it inlines and of the constants they freeze, so an edit of a
    constant of another module, or binding another law, gives another key."""
    entry = compiled(sigma_command)
    cells = [c.cell_contents for c in entry.py_func.__closure__]
    key = digest(sigma_command)
    assert cells == [key]
    loop = specialise(run_command, law_command=sigma_command)
    assert digest(loop) != digest(specialise(run_command, law_command=exact_command))
    # the constant as sigma_law binds it (what numba freezes), and a kernel it inlines
    monkeypatch.setitem(sigma_command.__globals__, "IDLE_TASK", 0.5)
    assert digest(sigma_command) != key
    monkeypatch.undo()
    assert digest(sigma_command) == key
    monkeypatch.setattr(saturation.sigma_step, "__code__", saturation.sigma.__code__)
    assert digest(sigma_command) != key
    assert digest(loop) != digest(run_command)


def test_a_kernel_that_calls_plain_python_is_refused() -> None:
    def helper(x: float) -> float:
        return x

    @kernel
    def uses_helper(x: float) -> float:
        return helper(x) + math.pi

    with pytest.raises(TypeError, match="helper, which is not a kernel"):
        digest(uses_helper)
