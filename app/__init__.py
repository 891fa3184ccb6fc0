"""kinserve: a Pinocchio-backed robot kinematics service."""

__version__ = "0.1.0"
