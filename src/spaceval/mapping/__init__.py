"""Map a space plan to the underwater robot: time scaling with equal disturbance-robustness degree (eq. 15)."""

from spaceval.mapping.time_scaling import (
    TimeScaling,
    dynamics_residual,
    lie_euler_rollout,
    lie_euler_step,
    time_scale,
)

__all__ = ["TimeScaling", "dynamics_residual", "lie_euler_rollout", "lie_euler_step", "time_scale"]
