"""Open-loop cycle controllers: the paper's protocol and the clocked schedules.

They live in :mod:`softventricle.envs.schedules` (the environments and the target library are
built from them); this module keeps the controllers' names for them.
"""

from __future__ import annotations

from softventricle.envs.schedules import BatchSchedule, PaperProtocol, Schedule

__all__ = ["BatchSchedule", "PaperProtocol", "Schedule"]
