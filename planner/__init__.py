"""The robot side of mrfetch: a headless PyBullet world with a Franka Panda that
plans picks with OMPL, reports their motion cost and executes them in physics.
"""
from planner.world import World

__all__ = ["World"]
