"""The six benchmark settings of Tang & Sukhatme (CoRL 2022), as named configs."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TaskSetting:
    name: str
    objects: tuple[int, int]  # inclusive range of objects on the table
    targets: tuple[int, int] | None  # inclusive range of targets; None: every object
    swap: bool = False
    clutter: bool = False
    min_clutter: float = 1.0  # clutter coefficient the start must reach when ``clutter``
    max_steps: int = 60  # step budget of one episode

    @property
    def selective(self) -> bool:
        return self.targets is not None


SETTINGS: dict[str, TaskSetting] = {
    s.name: s
    for s in (
        TaskSetting("rot", (3, 7), None),
        TaskSetting("rot-swap", (3, 7), None, swap=True),
        TaskSetting("rot-sel", (3, 7), (1, 5)),
        TaskSetting("rot-swap-sel", (3, 7), (2, 5), swap=True),
        TaskSetting("rot-clutter-sel", (16, 20), (5, 10), clutter=True, max_steps=90),
        TaskSetting("rot-swap-clutter-sel", (16, 20), (5, 10), swap=True, clutter=True, max_steps=90),
    )
}


# The sequencing benchmark (paper Table 3): 10 targets among 10 or 20 objects.
SEQUENCING_SETTINGS: dict[str, TaskSetting] = {
    s.name: s
    for s in (
        TaskSetting("seq-10", (10, 10), None, max_steps=60),
        TaskSetting("seq-20", (20, 20), (10, 10), clutter=True, min_clutter=0.0, max_steps=90),
    )
}


def get_setting(name: str) -> TaskSetting:
    known = {**SETTINGS, **SEQUENCING_SETTINGS}
    if name not in known:
        raise ValueError(f"unknown setting {name!r}; choose from {', '.join(known)}")
    return known[name]
