"""Gymnasium environments of the soft robotic ventricle, registered on import.

``import softventricle.envs`` registers ``SoftVentricle/TCPA-v0`` and ``SoftVentricle/SEA-v0``;
``gymnasium.make("softventricle.envs:SoftVentricle/TCPA-v0")`` imports and registers in one
call. Each id has a native vector entry point for the reduced backend
(``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``).
"""

from __future__ import annotations

import gymnasium

STEPS_PER_CYCLE = 300
"""Control steps in one 30 s cycle at the default 0.1 s control step."""

EPISODE_CYCLES = 5
"""Cycles per episode of the registered ids (their ``max_episode_steps``)."""

ENV_IDS: dict[str, str] = {"SoftVentricle/TCPA-v0": "tcpa", "SoftVentricle/SEA-v0": "sea"}
"""Registered ids and their presets."""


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


register_envs()
