"""A wind gust as an FMU, written with pythonfmu: the force the wind puts on the airframe.

Built by ``examples/wind_gust.py`` (``pythonfmu build`` does the same) into
``WindGust.fmu``. The module name ``quadfmu_example_wind_gust`` is unique on purpose:
pythonfmu FMUs flown in one process share one interpreter, and two FMU scripts of the same
module name collide (docs/tools.md, Shared interpreter).

The gust is the "1 - cosine" discrete gust of aircraft loads analysis: a horizontal wind
that blows towards ``heading`` (rad, from world x towards world y) with speed

    V(t) = v_peak / 2 * (1 - cos(2 pi (t - t_gust) / duration))
           for t_gust <= t <= t_gust + duration

and 0 otherwise. The force on the vehicle is the drag of the air moving past it, in world
axes (what the plant's ``Fd_x Fd_y Fd_z`` inputs take, docs/model.md, External disturbance
inputs):

    F = 1/2 rho cd_area |V_w - v| (V_w - v),  V_w = V(t) [cos heading, sin heading, 0]

with ``v`` the vehicle's world velocity (inputs ``vx vy vz`` from the plant).

Timing (docs/timing.md, Disturbance inputs): the outputs are instant outputs. After
``doStep(t_k, h)`` they are the force at t_{k+1}, computed from the velocity the gust was
given; stepped after the plant (Gauss-Seidel order ``[..., "plant", "trajectory",
"gust"]``) that is the plant's velocity at t_{k+1}, so the plant holds over [t_k, t_{k+1})
the force at t_k, and row k of the record shows the force next to the state it came from.
Under Jacobi the force is still the one for t_k, computed from the velocity at t_{k-1}.
"""

from __future__ import annotations

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial


class WindGust(Fmi2Slave):
    """1 - cosine horizontal gust; outputs the drag force it puts on the vehicle."""

    description = "1 - cosine wind gust: world-frame drag force on a vehicle (quadfmu example)"

    PARAMETERS = (
        ("t_gust", "s", "Start of the gust", 2.0),
        ("duration", "s", "Length of the gust (> 0)", 2.0),
        ("v_peak", "m/s", "Peak wind speed", 4.0),
        ("heading", "rad", "Direction the wind blows towards, from world x towards y", 0.0),
        ("rho", "kg/m3", "Air density", 1.225),
        ("cd_area", "m2", "Drag coefficient times frontal area of the vehicle", 0.05),
    )
    INPUTS = (("vx", "m/s"), ("vy", "m/s"), ("vz", "m/s"))
    OUTPUTS = (("Fd_x", "N"), ("Fd_y", "N"), ("Fd_z", "N"), ("wind_x", "m/s"),
               ("wind_y", "m/s"))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, _unit, desc, start in self.PARAMETERS:
            setattr(self, name, start)
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, description=desc))
        for name, _unit in self.INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        description=f"vehicle world velocity, {name[1]}"))
        for name, _unit in self.OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        initial=Fmi2Initial.calculated))

    def wind(self, t: float) -> float:
        """The gust's wind speed at ``t``, m/s."""
        s = (t - self.t_gust) / self.duration
        return 0.5 * self.v_peak * (1.0 - math.cos(2.0 * math.pi * s)) if 0.0 <= s <= 1.0 else 0.0

    def _update(self, t: float) -> None:
        w = self.wind(t)
        self.wind_x, self.wind_y = w * math.cos(self.heading), w * math.sin(self.heading)
        rx, ry, rz = self.wind_x - self.vx, self.wind_y - self.vy, -self.vz
        k = 0.5 * self.rho * self.cd_area * math.sqrt(rx * rx + ry * ry + rz * rz)
        self.Fd_x, self.Fd_y, self.Fd_z = k * rx, k * ry, k * rz

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.t0 = float(start_time)

    def exit_initialization_mode(self):
        if not self.duration > 0.0:  # pythonfmu: an exception here is fmi2Fatal, message logged
            raise ValueError(f"duration={self.duration!r}: it must be > 0 s")
        self._update(getattr(self, "t0", 0.0))  # the force at t0, from the start values of v

    def do_step(self, current_time, step_size):
        self._update(current_time + step_size)
        return True
