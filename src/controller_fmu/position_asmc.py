"""PositionASMC FMU: the paper's adaptive RBFNN state-constrained SMC.

Law: docs/controllers.md#proposed-position-controller; ports: docs/ports.md#roles-and-ports.
"""

from controller_fmu.laws import asmc
from controller_fmu.laws.common import axis_param_vars
from controller_fmu.position_slave import PositionSlave
from fmu_base.ports import parameter_vars, real_var

Params = asmc.ASMCParams
_XBAR = "xbar = [xd yd zd vxd vyd vzd x y z vx vy vz]; entries 4-6 and 10-12 in m/s"
_FHAT = "RBF estimate Fhat, world {}, used for the command"


class PositionASMC(PositionSlave):
    """Adaptive constrained SMC: s1 = ė1 + σ·sat_L(e1), a = ẍd + σHė1 + F̂ + a1·tanh(a2·s1) + ..."""

    DESCRIPTION = (
        "Adaptive RBFNN state-constrained sliding-mode position controller of An, Zhou & Wang "
        "(2024), eqs. (6)-(12), (22)-(24): thrust and desired roll/pitch"
    )
    OUTPUTS = (
        *PositionSlave.OUTPUTS,
        *(real_var(f"Fhat_{a}", "m/s2", _FHAT.format(a), interval=True) for a in "xyz"),
    )
    PARAMETERS = (
        *axis_param_vars(Params, "sigma", "1/s", "sliding-surface gain sigma, {axis}"),
        *axis_param_vars(Params, "a1", "m/s2", "tanh reaching gain a1, {axis}"),
        *axis_param_vars(Params, "a2", "s/m", "tanh slope a2 (tanh(a2*s1)), {axis}"),
        *axis_param_vars(Params, "a3", "m/s2", "sign reaching gain a3, {axis}"),
        *parameter_vars(Params, (
            ("a4", "m/s3", "adaptation gain of W, eq. (22); -1 = the preset's value"),
            ("a5", "s/m", "adaptation gain of the centres c, eq. (23); -1 = preset's"),
            ("a6", "s/m", "adaptation gain of the widths rho, eq. (24); -1 = preset's"),
            ("E_max", "m", "position-error constraint E_max of sat_L and H, eq. (6)"),
            ("m_nom", "kg", "vehicle mass known to the controller"),
            ("g", "m/s2", "gravitational acceleration fed forward"),
            ("n_neurons", "1", "number of RBF neurons"),
            ("tilt_max", "rad", "limit of the desired roll and pitch angles"),
            ("rho_min", "1", "floor of |rho_j| kept by projection (xbar units)"),
            ("seed", "1", "seed of the initial RBF draw (numpy default_rng)"),
            ("preset", "1", "RBF preset: 0 = paper (raw xbar), 1 = active (normalised)"),
            ("adapt", "1", "1 = adapt W, c, rho; 0 = freeze them"),
            ("xbar_offset", "m", f"offset of the active preset's normalisation; {_XBAR}"),
            ("xbar_scale", "m", f"scale of the active preset's normalisation; {_XBAR}"),
        )),
    )  # fmt: skip

    def make_law(self, params):
        return asmc.make_law(params)
