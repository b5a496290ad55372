"""Style only (single-clip imitation): no goal and no task reward, w_G = 0."""

from amprl.tasks.base import Task


class StyleTask(Task):
    name = "style"
    goal_dim = 0
    task_reward_weight = 0.0
