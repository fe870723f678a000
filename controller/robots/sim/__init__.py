"""The PyBullet simulation of the xArm 6 with the F/T sensor and ultrasound probe."""

from controller.robots.sim.sim_robot import ContactReading, SimRobot

__all__ = ["ContactReading", "SimRobot"]
