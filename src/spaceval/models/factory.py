"""The nominal model of a platform: the one place that turns platform data into a dynamics model."""

from __future__ import annotations

from typing import TYPE_CHECKING

from spaceval.models.control_affine import ControlAffineModel
from spaceval.models.hydrodynamics import UnderwaterModel
from spaceval.models.rigid_body import SpaceRobotModel

if TYPE_CHECKING:
    from spaceval.platforms.loader import Platform


def nominal_model(platform: Platform, orbital: bool = False) -> ControlAffineModel:
    """M_uw for an underwater platform, M_sp for a space one (with CW terms if ``orbital`` and the
    platform has an orbit block)."""
    if platform.kind == "underwater":
        if platform.hydro is None:
            raise ValueError(f"underwater platform '{platform.name}' has no hydrodynamic parameters")
        return UnderwaterModel(platform.rigid_body, platform.hydro)
    return SpaceRobotModel(platform.rigid_body, platform.orbit if orbital else None)
