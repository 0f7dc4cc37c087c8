"""PositionASMC FMU: the paper's adaptive RBFNN state-constrained SMC (SPEC §4, §9)."""

from controller_fmu.laws import asmc
from controller_fmu.laws.common import (
    POSITION_INPUTS,
    POSITION_OUTPUTS,
    axis_param_vars,
    param_var,
    port_vars,
)
from fmu_base.ports import R
from fmu_base.slave import QuadSlave

P = asmc.ASMCParams
_XBAR = "xbar = [xd yd zd vxd vyd vzd x y z vx vy vz]; entries 4-6 and 10-12 in m/s"


class PositionASMC(QuadSlave):
    """Adaptive constrained SMC: s1 = ė1 + σ·sat_L(e1), a = ẍd + σHė1 + F̂ + a1·tanh(a2·s1) + ..."""

    DESCRIPTION = (
        "Adaptive RBFNN state-constrained sliding-mode position controller of An, Zhou & Wang "
        "(2024), eqs. (6)-(12), (22)-(24): thrust and desired roll/pitch"
    )
    INPUTS = port_vars(POSITION_INPUTS)
    OUTPUTS = (
        *port_vars(POSITION_OUTPUTS, interval=True),
        R("Fhat_x", "m/s2", "RBF estimate Fhat, world x, used for the command", interval=True),
        R("Fhat_y", "m/s2", "RBF estimate Fhat, world y, used for the command", interval=True),
        R("Fhat_z", "m/s2", "RBF estimate Fhat, world z, used for the command", interval=True),
    )
    PARAMETERS = (
        *axis_param_vars(P, "sigma", "1/s", "sliding-surface gain sigma, {axis}"),
        *axis_param_vars(P, "a1", "m/s2", "tanh reaching gain a1, {axis}"),
        *axis_param_vars(P, "a2", "s/m", "tanh slope a2 (tanh(a2*s1)), {axis}"),
        *axis_param_vars(P, "a3", "m/s2", "sign reaching gain a3, {axis}"),
        param_var(P, "a4", "m/s3", "adaptation gain of W, eq. (22); -1 = the preset's value"),
        param_var(P, "a5", "s/m", "adaptation gain of the centres c, eq. (23); -1 = preset's"),
        param_var(P, "a6", "s/m", "adaptation gain of the widths rho, eq. (24); -1 = preset's"),
        param_var(P, "E_max", "m", "position-error constraint E_max of sat_L and H, eq. (6)"),
        param_var(P, "m_nom", "kg", "vehicle mass known to the controller"),
        param_var(P, "g", "m/s2", "gravitational acceleration fed forward"),
        param_var(P, "n_neurons", "1", "number of RBF neurons"),
        param_var(P, "tilt_max", "rad", "limit of the desired roll and pitch angles"),
        param_var(P, "rho_min", "1", "floor of |rho_j| kept by projection (xbar units)"),
        param_var(P, "seed", "1", "seed of the initial RBF draw (numpy default_rng)"),
        param_var(P, "preset", "1", "RBF preset: 0 = paper (raw xbar), 1 = active (normalised)"),
        param_var(P, "adapt", "1", "1 = adapt W, c, rho; 0 = freeze them"),
        R("xbar_offset", "m", f"offset of the active preset's normalisation; {_XBAR}",
          asmc.XBAR_OFFSET_DEFAULT, shape=(12,)),
        R("xbar_scale", "m", f"scale of the active preset's normalisation; {_XBAR}",
          asmc.XBAR_SCALE_DEFAULT, shape=(12,)),
    )  # fmt: skip

    def make_law(self, params):
        return asmc.make_law(params)
