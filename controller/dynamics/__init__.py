"""Pinocchio model of the arm + probe: M, h, J and J̇q̇ at the probe-tip frame (the same URDF as the plant)."""

from controller.dynamics.arm_model import ArmModel, DynamicsState, IkSolution

__all__ = ["ArmModel", "DynamicsState", "IkSolution"]
