"""Open-loop cycle controllers: the paper's protocol and clocked schedules.

They are model inputs as well as controllers, so they are defined in
:mod:`softventricle.models.physics.protocols` (the layers point down: models ← envs ←
controllers ← scripts) and offered here under the controllers' names.
"""

from softventricle.models.physics.protocols import BatchSchedule, PaperProtocol, Schedule

__all__ = ["BatchSchedule", "PaperProtocol", "Schedule"]
