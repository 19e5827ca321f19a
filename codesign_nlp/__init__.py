"""codesign_nlp: simultaneous design and motion optimization of robots.

A robot's kinematic design (SE(3) frames on a Pinocchio model) and its motion
(B-spline joint trajectories) are optimised together for the effort
1/2 int tau^T tau dt of the tasks it repeats, with torque derivatives from the
recursive differential dynamics (Kwon-Choi-Park) inside an Ipopt NLP.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
