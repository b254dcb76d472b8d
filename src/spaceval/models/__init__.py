"""Dynamics models (NumPy and CasADi from one definition): M_sp, M_uw, orbital CW terms, M_spL, integrators.

* :mod:`~spaceval.models.backend` – float / NumPy-batch / CasADi evaluation of one set of equations
* :mod:`~spaceval.models.quaternion` – [qw, qx, qy, qz] Hamilton quaternions, body -> world
* :mod:`~spaceval.models.control_affine` – the common ``ẋ = f + g u + C d`` machinery of 13-state models
* :mod:`~spaceval.models.rigid_body` – M_sp (optionally with Clohessy–Wiltshire terms)
* :mod:`~spaceval.models.hydrodynamics` – M_uw (Fossen 2021, FLU / z-up)
* :mod:`~spaceval.models.orbital` – CW acceleration and closed-form solution (Hill frame)
* :mod:`~spaceval.models.linear` – M_spL planning model
* :mod:`~spaceval.models.integrators` – RK4 / Euler steps, rollouts, CasADi RK4 Function
"""

from spaceval.models.control_affine import ControlAffineModel
from spaceval.models.hydrodynamics import UnderwaterModel
from spaceval.models.linear import LinearPlanningModel
from spaceval.models.params import HydroParams, OrbitParams, RigidBodyParams
from spaceval.models.rigid_body import SpaceRobotModel

__all__ = [
    "ControlAffineModel",
    "HydroParams",
    "LinearPlanningModel",
    "OrbitParams",
    "RigidBodyParams",
    "SpaceRobotModel",
    "UnderwaterModel",
]
