"""Names, units and defaults that both sides share: the analytic models and the MuJoCo robot.

The one source of: the state, input, output and signal names, the columns of a
trajectory (``trajectory.csv``, the MCAP's numeric channels), every column's unit
(one spelling: SI symbols, ``*`` for products, ``1`` for dimensionless), and the
defaults of a run (timestep, MuJoCo integrator, motor model, physics variant).
The CLI's choices and help text are built from it. Strings only: importing it
imports nothing (``analytic`` never imports MuJoCo; :mod:`diffbot_mj.robot` maps
the integrator names onto MuJoCo's enums).
"""

from __future__ import annotations


__all__ = ["STATES", "REDUCED_STATES", "INPUTS", "OUTPUTS", "SIGNALS", "COLUMNS", "EXTRA_COLUMNS", "MUJOCO_COLUMNS",
           "UNITS", "ANALYTIC_MODELS", "INTEGRATORS", "MOTORS", "PHYSICS", "DEFAULT_DT", "DEFAULT_INTEGRATOR",
           "DEFAULT_MOTOR", "DEFAULT_PHYSICS", "POSE_SOURCES"]


#: The paper's 8-state model (11-14): motor currents, motor-side speeds, load torques, chassis speeds.
STATES: tuple[str, ...] = ("i_L", "i_P", "omega_L", "omega_P", "M_L", "M_P", "v_B", "omega_B")
#: The reduced 4-state state-space form (16-18).
REDUCED_STATES: tuple[str, ...] = ("i_L", "i_P", "omega_L", "omega_P")
#: The inputs: duty of each motor's supply voltage, in [-1, 1] (the motor gets u U_0).
INPUTS: tuple[str, ...] = ("u_L", "u_P")
#: The outputs of the reduced form: chassis speed and yaw rate.
OUTPUTS: tuple[str, ...] = ("v_B", "omega_B")
#: The six signals the models are compared and fitted on (currents, motor-side speeds, chassis speeds).
SIGNALS: tuple[str, ...] = ("i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B")

#: The columns of ``trajectory.csv`` of every model (speeds omega_L, omega_P motor side):
#: time, inputs, signals, heading and the contact points of (9), (10).
COLUMNS: tuple[str, ...] = (
    "t", "u_L", "u_P", "i_L", "i_P", "omega_L", "omega_P", "v_B", "omega_B", "alpha",
    "x_B", "y_B", "x_L", "y_L", "x_P", "y_P", "x_K", "y_K",
)
#: What the analytic models add: load torques (12a,b) and the centre of gravity T.
EXTRA_COLUMNS: tuple[str, ...] = ("M_L", "M_P", "x_T", "y_T")
#: What the MuJoCo recording adds: normal loads, friction demand |F_t| / N (slip where it reaches mu), slip speeds,
#: contact heights, chassis attitude and height, contacts other than the wheels' and casters',
#: the outrigger caster's load.
MUJOCO_COLUMNS: tuple[str, ...] = ("N_L", "N_P", "N_K", "fd_L", "fd_P", "slip_L", "slip_P", "slip_K",
                                   "z_L", "z_P", "z_K", "tilt", "roll", "pitch", "z_B", "n_other_contacts",
                                   "N_K2")

#: Unit of every column and state (SI; one spelling everywhere: tables, CSV headers, MCAP metadata).
UNITS: dict[str, str] = {
    "t": "s", "u_L": "1", "u_P": "1", "i_L": "A", "i_P": "A", "omega_L": "rad/s", "omega_P": "rad/s",
    "v_B": "m/s", "omega_B": "rad/s", "alpha": "rad", "x_B": "m", "y_B": "m", "x_L": "m", "y_L": "m",
    "x_P": "m", "y_P": "m", "x_K": "m", "y_K": "m", "M_L": "N*m", "M_P": "N*m", "x_T": "m", "y_T": "m",
    "N_L": "N", "N_P": "N", "N_K": "N", "N_K2": "N", "fd_L": "1", "fd_P": "1", "slip_L": "m/s",
    "slip_P": "m/s", "slip_K": "m/s", "z_L": "m", "z_P": "m", "z_K": "m", "tilt": "rad", "roll": "rad",
    "pitch": "rad", "z_B": "m", "n_other_contacts": "1",
}

#: The analytic models: the paper's (reduced, exact zero-order hold), its 8-state DAE, the rigid body.
ANALYTIC_MODELS: tuple[str, ...] = ("paper", "paper-dae", "rigid")
#: MuJoCo integrators a run may use.
INTEGRATORS: tuple[str, ...] = ("rk4", "implicitfast", "implicit", "euler")
#: Motor models of the MuJoCo robot: the native plugin, the same physics as Python callbacks,
#: MuJoCo's own dcmotor (no shared supply resistance).
MOTORS: tuple[str, ...] = ("plugin", "callback", "builtin")
#: Physics variants of the MuJoCo robot (docs/limits.md).
PHYSICS: tuple[str, ...] = ("paper", "real")

#: Default timestep [s] of every run and of the analytic output grid.
DEFAULT_DT = 1e-3
DEFAULT_INTEGRATOR = "rk4"
DEFAULT_MOTOR = "plugin"
DEFAULT_PHYSICS = "paper"

#: Where the closed loop's path follower takes the pose it steers by: wheel odometry, or ground truth.
POSE_SOURCES: tuple[str, ...] = ("odometry", "truth")
