"""Rule-based braking controllers, each a predict() over a batch of observations (:mod:`agents.base`)."""

from .controllers import (ConstantTorque, CreepOracle, OptimalConstantTorque, SlipPI, WheelSlideProtection,
                          optimal_constant_torque)

__all__ = ["ConstantTorque", "CreepOracle", "OptimalConstantTorque", "SlipPI", "WheelSlideProtection",
           "optimal_constant_torque"]
