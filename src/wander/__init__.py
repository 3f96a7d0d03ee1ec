"""WANDER: open control stack for a walking-assistive omnidirectional exo-robot."""
