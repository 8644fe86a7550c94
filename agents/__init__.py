"""Agents for HSBrake, in layers: the predict protocol (``base``), rule-based controllers (``baselines``), the
stable-baselines3 side of the shipped recipes (``rl``), the reporting protocol (``protocol``) and the experiment
manager behind train.py (``training``); ``registry`` names them all."""

from .base import Agent, Controller
from .baselines import ConstantTorque, CreepOracle, OptimalConstantTorque, SlipPI, WheelSlideProtection, optimal_constant_torque

__all__ = ["Agent", "Controller", "ConstantTorque", "CreepOracle", "OptimalConstantTorque", "SlipPI",
           "WheelSlideProtection", "optimal_constant_torque"]
