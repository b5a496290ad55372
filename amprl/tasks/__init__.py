"""Task plugins (paper §7, Appendix A): one small file each. ``make_task(cfg)`` builds one by name."""

from __future__ import annotations

from amprl.config import TaskConfig
from amprl.errors import ConfigError
from amprl.tasks.base import Task


def _registry() -> dict[str, type[Task]]:
    from amprl.tasks.dribble import DribbleTask
    from amprl.tasks.heading import HeadingTask
    from amprl.tasks.location import LocationTask
    from amprl.tasks.obstacles import ObstaclesTask
    from amprl.tasks.strike import StrikeTask
    from amprl.tasks.style import StyleTask
    from amprl.tasks.track import TrackTask

    return {t.name: t for t in (StyleTask, HeadingTask, LocationTask, DribbleTask, StrikeTask, ObstaclesTask,
                                        TrackTask)}


TASK_NAMES = ("style", "heading", "location", "dribble", "strike", "obstacles", "track")


def make_task(cfg: TaskConfig | str) -> Task:
    if isinstance(cfg, str):
        if cfg not in TASK_NAMES:
            raise ConfigError(f"unknown task '{cfg}'; known tasks: {', '.join(TASK_NAMES)}")
        cfg = TaskConfig(name=cfg)
    try:
        return _registry()[cfg.name](cfg)
    except KeyError:
        raise ConfigError(f"unknown task '{cfg.name}'; known tasks: {', '.join(TASK_NAMES)}") from None
