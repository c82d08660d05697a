"""Tasks: each condition compiled to rows ``J dq ~= e`` of the least squares (one class per file).

After ``pin.computeJointJacobians(model, data, q)``, a task's
``update(model, data, q, e_out)`` writes its error rows, already scaled by
``sqrt(importance)`` (and by the rotation length for orientation rows), leaves
its unscaled residuals in ``err_pos_m`` and ``err_rot_rad``, and returns how
many rows it wrote (0 when an inequality-like task is inactive);
``jacobian(model, data, q, J_out)`` then writes the matching Jacobian rows.
Errors and Jacobians are apart so that a converged iterate costs no Jacobian.
"""

from modan_usd.solvers.ik.tasks.com_task import ComTask, support_polygon
from modan_usd.solvers.ik.tasks.frame_task import FrameTask
from modan_usd.solvers.ik.tasks.posture_task import PostureTask

Task = FrameTask | PostureTask | ComTask

__all__ = ["ComTask", "FrameTask", "PostureTask", "Task", "support_polygon"]
