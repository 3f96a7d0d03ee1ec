"""The direction-based variable admittance controller and its safety supervisor.

The maths (``law``, ``wrench_filter``, ``supervisor``, ``pipeline``; the
velocity and acceleration limits are ``wander.motion``'s) is plain numpy
with no I/O; ``node`` wraps it for Zenoh.
"""
