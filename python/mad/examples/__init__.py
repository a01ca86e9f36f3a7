"""Small envs written to show and test ``mad`` on an env it does not know: pure Python and
Gymnasium, no dependency beyond it (see the README's "Your own env").

* :class:`PointMassGoalEnv`: a goal env (dict observations with ``observation``,
  ``achieved_goal``, ``desired_goal``; ``info["success"]``) where a ball with momentum is
  pushed by 2-D forces around a wall; and :func:`waypoint_controller`, a noisy controller
  that records data in it as a user's own would, and :func:`proportional_controller`, the
  straight-line baseline.
"""

from .point_mass import PointMassGoalEnv, proportional_controller, waypoint_controller

__all__ = ["PointMassGoalEnv", "proportional_controller", "waypoint_controller"]
