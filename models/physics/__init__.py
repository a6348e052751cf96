"""The physics: the paper's AWK3 pump, its actuators, their solvers, and the MuJoCo model of the rig.

Reduced-order (plain numpy and scipy, no MuJoCo, no RL, no rendering; a test holds that):
:mod:`.parameters` (Tables 1–2, presets, validation), :mod:`.tcpa_types` (Table 1),
:mod:`.units` (the one place mmHg and mL meet SI), :mod:`.actuation` (Eqs. 15–24, E7, F8, F9),
:mod:`.awk3` (the model's right-hand side), :mod:`.solvers` (reference and batched),
:mod:`.metrics`, :mod:`.wk3` (Eq. 8), :mod:`.limits` (where Table 2 cannot give the paper's
figures), :mod:`.simulate` (the entry point) and :mod:`.interface` (the action-driven physics
interface both backends implement, re-exported here: ``from softventricle.models.physics import
ReducedPhysics``). Rigid-body (MuJoCo): :mod:`.mjcf` and :mod:`.rigid`, imported only when used.
"""

from softventricle.models.physics.interface import (
    P_LIMIT_MMHG,
    READOUT_UNITS,
    READOUTS,
    TCPA_ACTIONS,
    BatchReducedPhysics,
    PhysicalRangeError,
    ReducedPhysics,
    ReducedState,
    check_action,
    check_control_step,
)

__all__ = ["P_LIMIT_MMHG", "READOUT_UNITS", "READOUTS", "TCPA_ACTIONS", "BatchReducedPhysics", "PhysicalRangeError",
           "ReducedPhysics", "ReducedState", "check_action", "check_control_step"]
