"""Unit tests of the reference trajectories (docs/trajectories.md): pure Python, no FMI."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from plant_fmu.trajectory import SHAPES, TrajectoryLaw, TrajectoryParams, evaluate, quintic
from plant_fmu.trajectory_fmu import Trajectory

OUT = {n: i for i, n in enumerate(TrajectoryLaw.OUTPUTS)}

CASES = {
    "circle": TrajectoryParams(),
    "circle-moved": TrajectoryParams(radius=1.5, z_amp=0.7, period=13.0, cx=1, cy=-2, cz=4,
                                     psi_amp=0.4, psi_c=0.3),
    "eight": TrajectoryParams(shape=1, radius=1.2, period=20.0, cx=0.5, cy=-0.5, cz=2.0),
    "spiral": TrajectoryParams(shape=2, radius=0.8, period=25.0, vz=0.15, cz=0.5, psi_amp=0.5),
    "hover": TrajectoryParams(shape=3, cx=1.0, cy=2.0, cz=3.0, psi_c=0.2),
    "step": TrajectoryParams(shape=4, cx=0.1, cy=0.2, cz=1.0, x_end=1.5, y_end=-1.0, z_end=3.0,
                             t_step=2.0, t_blend=3.0, psi_c=-0.4),
}  # fmt: skip

TIMES = [0.0, 0.37, 1.9, 2.5, 3.2, 4.1, 4.9, 6.0, 17.3, 61.7]


@pytest.mark.parametrize("case", sorted(CASES))
def test_derivatives_match_central_differences(case):
    p = CASES[case]
    dt = 1e-5
    for t in TIMES:
        y = np.array(evaluate(t, p))
        yp = np.array(evaluate(t + dt, p))
        ym = np.array(evaluate(t - dt, p))
        fd = (yp - ym) / (2 * dt)
        # positions -> velocities, velocities -> accelerations
        assert_allclose(fd[0:3], y[3:6], rtol=1e-7, atol=1e-8, err_msg=f"{case} v t={t}")
        assert_allclose(fd[3:6], y[6:9], rtol=1e-6, atol=1e-7, err_msg=f"{case} a t={t}")
        # psi -> dpsi -> ddpsi
        assert_allclose(fd[9], y[10], rtol=1e-7, atol=1e-8, err_msg=f"{case} dpsi t={t}")
        assert_allclose(fd[10], y[11], rtol=1e-6, atol=1e-7, err_msg=f"{case} ddpsi t={t}")
        # second differences of positions and psi give the accelerations directly
        d2 = 1e-3
        fd2 = (np.array(evaluate(t + d2, p)) - 2 * y + np.array(evaluate(t - d2, p))) / d2**2
        assert_allclose(fd2[[0, 1, 2, 9]], y[[6, 7, 8, 11]], rtol=1e-5, atol=1e-5)


def test_default_is_papers_circle():
    p = TrajectoryParams()
    w = math.pi / 20
    for t in TIMES:
        y = evaluate(t, p)
        assert_allclose(
            [y[OUT["xd"]], y[OUT["yd"]], y[OUT["zd"]], y[OUT["psid"]]],
            [0.5 * math.cos(w * t), 0.5 * math.sin(w * t), 3 - 2 * math.cos(w * t),
             math.sin(w * t)],
            rtol=1e-14, atol=1e-15,
        )  # fmt: skip


def test_eight_is_gerono():
    p = CASES["eight"]
    w = 2 * math.pi / p.period
    for t in TIMES:
        y = evaluate(t, p)
        a = p.radius * math.sin(w * t)
        assert_allclose(
            y[:3], [p.cx + a, p.cy + a * math.cos(w * t), p.cz], rtol=1e-14, atol=1e-14
        )


def test_spiral_climbs():
    p = CASES["spiral"]
    assert_allclose([evaluate(t, p)[OUT["zd"]] for t in TIMES], [p.cz + p.vz * t for t in TIMES],
                    rtol=1e-14, atol=1e-14)  # fmt: skip


def test_step_endpoints_and_smoothness():
    p = CASES["step"]
    start = evaluate(p.t_step - 1.0, p)
    end = evaluate(p.t_step + p.t_blend + 1.0, p)
    assert_allclose(start, [p.cx, p.cy, p.cz, 0, 0, 0, 0, 0, 0, p.psi_c, 0, 0], atol=0)
    assert_allclose(end, [p.x_end, p.y_end, p.z_end, 0, 0, 0, 0, 0, 0, p.psi_c, 0, 0], atol=0)
    # position, velocity and acceleration continuous across both ends of the blend
    for tb in (p.t_step, p.t_step + p.t_blend):
        lo, hi = np.array(evaluate(tb - 1e-9, p)), np.array(evaluate(tb + 1e-9, p))
        assert_allclose(lo[:9], hi[:9], rtol=0, atol=1e-7)
    mid = evaluate(p.t_step + 0.5 * p.t_blend, p)
    assert_allclose(mid[0], 0.5 * (p.cx + p.x_end), rtol=1e-14)
    assert_allclose(quintic(0.5), (0.5, 1.875, 0.0), rtol=1e-14, atol=1e-14)


def test_hover_is_constant():
    p = CASES["hover"]
    for t in TIMES:
        assert evaluate(t, p) == [1.0, 2.0, 3.0, 0, 0, 0, 0, 0, 0, 0.2, 0, 0]


def test_law_timing():
    p = CASES["circle-moved"]
    law = TrajectoryLaw(p)
    assert law.initial_outputs(0.25) == evaluate(0.25, p)
    assert law.step(0.25, 0.01, ()) == evaluate(0.26, p)
    assert law.get_state() == {}  # the trajectory is a function of time: no state to save
    law.set_state({})
    assert law.step(0.5, 0.01, ()) == evaluate(0.51, p)  # a restore changes nothing


@pytest.mark.parametrize(
    "name, value",
    [
        ("shape", 5),
        ("shape", -1),
        ("shape", 1.0),
        ("period", 0.0),
        ("period", -40.0),
        ("t_blend", 0.0),
        ("radius", -0.5),
        ("cz", float("nan")),
        ("vz", float("inf")),
    ],
)
def test_bad_parameter_raises_naming_it(name, value):
    with pytest.raises(ValueError, match=rf"parameter {name}={value!r} is invalid"):
        TrajectoryParams(**{name: value})


def test_fmu_declarations_match_law():
    assert tuple(v.name for v in Trajectory.OUTPUTS) == TrajectoryLaw.OUTPUTS
    assert tuple(v.name for v in Trajectory.INPUTS) == TrajectoryLaw.INPUTS == ()
    defaults = TrajectoryParams()
    assert [v.name for v in Trajectory.PARAMETERS] == [
        f.name for f in dataclasses.fields(TrajectoryParams)
    ]
    for v in Trajectory.PARAMETERS:
        assert v.start == getattr(defaults, v.name), v.name
        assert v.type == ("Integer" if v.name == "shape" else "Real"), v.name
    for v in (*Trajectory.OUTPUTS, *Trajectory.PARAMETERS):
        assert v.unit and v.description, v.name
    assert not any(v.interval for v in Trajectory.OUTPUTS)
    assert_allclose([v.start for v in Trajectory.OUTPUTS],
                    TrajectoryLaw(defaults).initial_outputs(0.0), rtol=0, atol=0)  # fmt: skip
    assert set(SHAPES) == {0, 1, 2, 3, 4}
