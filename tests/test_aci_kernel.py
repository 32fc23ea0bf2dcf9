"""The compiled collaborative controller (:mod:`cocarry.controllers.aci_kernel`) runs the same
law as the Python path: the same reference every step, through switches, retuning, a window
change and a ring that must grow; and its cache follows the source it is composed of."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from cocarry.controllers import aci_kernel, jit
from cocarry.controllers.aci import CollaborativeController, make_controller, switch_controller
from cocarry.controllers.reference import adaptive_index

P0 = np.array([0.6, 0.0, 1.0])
Q0 = np.array([1.0, 0.0, 0.0, 0.0])


def _run(kernel: str, dt: float, seed: int) -> tuple[np.ndarray, CollaborativeController]:
    """2000 steps of noisy forces and a hand that rests, moves and rests, with a switch to the
    baseline and back, a retune and a longer then shorter window; one row per step."""
    rng = np.random.default_rng(seed)
    c = make_controller("aci", dt=0.002, kernel=kernel)
    c.reset(P0, Q0)
    rows = []
    for k in range(2000):
        moving = 200 <= k % 700 < 600
        f = rng.normal(0.0, 8.0, 3)
        v_h = rng.normal(0.0, 0.25, 3) * moving
        ref = c.update(f, v_h, dt)
        rows.append(
            np.concatenate(
                [[ref.alpha, ref.alpha_est], ref.v_adm, ref.v_h, ref.v_d, ref.p_world_d,
                 ref.twist_d, [c.reference_generator.disp_h_m]]
            )
        )  # fmt: skip
        if k == 700:
            c = switch_controller(c, "admittance")
        elif k == 1000:
            c = switch_controller(c, "aci")
        elif k == 1200:
            c.tune(mass_kg=4.0, damping_ns_m=20.0, eps_m=2e-4, rest_threshold_m=3e-3)
        elif k == 1400:
            c.tune(window_s=0.4)
        elif k == 1700:
            c.tune(window_s=0.2)
    return np.array(rows), c


@pytest.mark.parametrize(("dt", "seed"), [(0.002, 0), (0.002, 1), (0.0013, 2)])
def test_both_paths_give_the_same_reference_every_step(dt: float, seed: int) -> None:
    """Bit for bit, or within 1e-12 where compiled floating point may differ; dt = 1.3 ms is
    shorter than the nominal 2 ms the rings are sized for, so they grow."""
    compiled, c = _run("numba", dt, seed)
    python, _ = _run("python", dt, seed)
    assert compiled.shape == python.shape == (2000, 21)
    assert np.max(np.abs(compiled - python)) <= 1e-12
    alpha = compiled[:, 0]
    assert alpha.min() == 0.0 and alpha.max() > 0.3, "the run exercises the estimate"
    if dt < 0.002:
        assert len(c.reference_generator.window_h.buf) > round(0.4 / 0.002) + 2, "no growth"


def test_the_baseline_uses_no_estimate_on_either_path() -> None:
    for kernel in ("numba", "python"):
        c = make_controller("admittance", kernel=kernel)
        c.reset(P0, Q0)
        for _ in range(300):
            ref = c.update(np.array([5.0, 0.0, 0.0]), np.array([0.2, 0.0, 0.0]))
        assert ref.alpha == 0.0 and ref.alpha_est > 0.0
        np.testing.assert_array_equal(ref.v_d, ref.v_adm)


def test_the_compiled_rule_is_the_python_rule() -> None:
    """adaptive_index compiled into the kernel and as Python, over a grid with the rest rule,
    the ramp and the bare formula."""
    rule = aci_kernel._adaptive_index
    for d_adm in np.linspace(0.0, 0.05, 11):
        for d_h in np.linspace(0.0, 0.05, 11):
            for threshold, ramp in ((0.0, 0.0), (5e-3, 0.0), (5e-3, 1e-2)):
                args = (float(d_adm), float(d_h), 1e-4, threshold, ramp)
                assert rule(*args) == adaptive_index(*args)


def test_the_cache_name_follows_the_composed_source(monkeypatch: pytest.MonkeyPatch) -> None:
    """numba's cache checks only the kernel's own file: its name carries a digest of every
    function composed into it, so an edited rule is compiled afresh."""
    step = aci_kernel.controller_step.py_func
    name = step.__qualname__
    assert name == f"controller_step_{jit.source_digest([*aci_kernel._LEAVES, step])}"
    original = inspect.getsource

    def edited(fn: object) -> str:
        text = original(fn)  # type: ignore[arg-type]
        return text + "# edited\n" if fn is adaptive_index else text

    monkeypatch.setattr(jit.inspect, "getsource", edited)
    assert jit.source_digest([*aci_kernel._LEAVES, step]) != name.removeprefix("controller_step_")


def test_warm_up_compiles_the_signature_the_controller_uses() -> None:
    aci_kernel.warm_up()
    before = len(aci_kernel.controller_step.signatures)
    c = make_controller("aci", kernel="numba")
    c.reset(P0, Q0)
    for _ in range(5):
        c.update([1.0, 2.0, 3.0], (0.1, 0.0, 0.0))
    assert len(aci_kernel.controller_step.signatures) == before == 1
