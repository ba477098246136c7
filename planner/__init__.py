"""The robot side of mrfetch: a headless PyBullet world with a Franka Panda that
plans picks with OMPL, reports their motion cost and executes them in physics.
"""
from planner.execute import ExecuteConfig, ExecutionResult, execute, execution_time_s
from planner.plan import REASONS, PickPlan, PlanConfig, PlanningError, first_collision, plan_home, plan_pick
from planner.world import World

__all__ = [
    "World",
    "plan_pick",
    "plan_home",
    "PickPlan",
    "PlanConfig",
    "PlanningError",
    "REASONS",
    "first_collision",
    "execute",
    "execution_time_s",
    "ExecuteConfig",
    "ExecutionResult",
]
