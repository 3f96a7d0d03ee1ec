"""The direction-based variable admittance controller and its safety supervisor.

The maths (``law``, ``limits``, ``wrench_filter``, ``supervisor``, ``pipeline``)
is plain numpy with no I/O; ``node`` wraps it for Zenoh.
"""
