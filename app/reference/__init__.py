"""Textbook kinematics in plain numpy, the independent check on the Pinocchio-backed service.

Imports numpy only: neither Pinocchio nor any other part of ``app``.
"""
