"""Gymnasium environments of the soft robotic ventricle, registered on import.

``import softventricle.envs`` registers ``SoftVentricle/TCPA-v0`` and ``SoftVentricle/SEA-v0``
(the step level: the actuator command every control step) and ``SoftVentricle/TCPA-Cycle-v0``
(the cycle level: one step per cycle, the heating schedule's knobs as the action);
``gymnasium.make("softventricle.envs:SoftVentricle/TCPA-v0")`` imports and registers in one
call. Each step-level id has a native vector entry point for the reduced backend
(``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``).
"""

from __future__ import annotations

import gymnasium

STEPS_PER_CYCLE = 300
"""Control steps in one 30 s cycle at the default 0.1 s control step."""

EPISODE_CYCLES = 5
"""Cycles per episode of the registered ids (their ``max_episode_steps``)."""

ENV_IDS: dict[str, str] = {"SoftVentricle/TCPA-v0": "tcpa", "SoftVentricle/SEA-v0": "sea"}
"""Registered step-level ids and their presets."""

CYCLE_ENV_IDS: dict[str, str] = {"SoftVentricle/TCPA-Cycle-v0": "tcpa"}
"""Registered cycle-level ids and their presets (:mod:`softventricle.envs.cycle_env`)."""

CYCLE_EPISODE = 10
"""Cycles per episode of the cycle-level ids: the evaluation's ten (the tenth is scored)."""


def register_envs() -> None:
    """Register the ids (idempotent)."""
    for env_id, preset in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="softventricle.envs.ventricle_env:VentricleEnv",
            vector_entry_point="softventricle.envs.vector_env:VectorVentricleEnv",
            max_episode_steps=EPISODE_CYCLES * STEPS_PER_CYCLE,
            kwargs={"preset": preset},
        )
    for env_id, preset in CYCLE_ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="softventricle.envs.cycle_env:CycleEnv",
                               max_episode_steps=CYCLE_EPISODE, kwargs={"preset": preset})


register_envs()
