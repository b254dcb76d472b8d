"""Robot platforms as data files: ``load_platform(name_or_path)``, ``list_platforms()``."""

from spaceval.platforms.loader import (
    WRENCH_LABELS,
    Platform,
    Thrusters,
    list_platforms,
    load_platform,
    platform_from_doc,
)

__all__ = ["WRENCH_LABELS", "Platform", "Thrusters", "list_platforms", "load_platform", "platform_from_doc"]
