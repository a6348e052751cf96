"""The environments' arguments, checked together before anything is built.

:class:`~softventricle.envs.ventricle_env.VentricleEnv` and
:class:`~softventricle.envs.vector_env.VectorVentricleEnv` call :func:`check_env_arguments`
first: every argument of the wrong type or out of its range is a ``ValueError`` that names
it, its value and what it must be, before a target file is read or a model compiled. The
ranges that need the preset (parameter values, the control step against the cycle, the
physics step) are checked where the parameters are built, still before any step.
"""

from __future__ import annotations

import math
import os
from numbers import Integral, Real
from typing import Any

COUPLINGS: tuple[str, ...] = ("two-way", "one-way")
"""The rigid-body couplings (:data:`softventricle.models.physics.rigid.MODES`, without importing MuJoCo)."""

TCPA_ACTIONS: tuple[str, ...] = ("duty", "current")
"""What a TCPA action sets: the heating duty at the preset's current, or the current."""


def _number(name: str, value: Any, positive: bool = True, unit: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name}={value!r} is not a number" + (f" ({unit})" if unit else ""))
    if positive and not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r} is out of range: must be a finite number > 0 {unit}".rstrip())


def _flag(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise ValueError(f"{name}={value!r} is not valid: must be True or False")


def _mapping(name: str, value: Any, what: str) -> None:
    if value is not None and not isinstance(value, dict):
        raise ValueError(f"{name}={value!r} is not valid: must be a dict of {what} (or None)")


def check_render_options(render_mode: str | None, camera: str | None, width: Any, height: Any) -> None:
    """The render arguments, checked when the environment is made (not at its first frame).

    Raises:
        ValueError: for a render mode other than ``"rgb_array"`` or None; with ``"rgb_array"``,
            an unknown camera or a width or height outside the video's limits
            (:data:`softventricle.envs.video.LIMITS`: even sizes, 128 pixels for the panel).
    """
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode={render_mode!r} is not valid; valid: rgb_array or None")
    if render_mode is None:
        return
    from softventricle.envs import scenery
    from softventricle.envs.video import check_option

    check_option("width", width)
    check_option("height", height)
    if camera is not None and camera not in scenery.CAMERAS:
        raise ValueError(f"camera={camera!r} is not valid; valid: {', '.join(scenery.CAMERAS)}")


def check_env_arguments(
    *,
    coupling: Any = "two-way",
    params: Any = None,
    target: Any = None,
    randomize: Any = None,
    control_dt: Any = 0.1,
    physics_dt: Any = None,
    tcpa_action: Any = "duty",
    I_max: Any = 0.6,
    weights: Any = None,
    lookahead: Any = 4,
    lookahead_dt: Any = 0.5,
    targets_file: Any = None,
    target_plant: Any = False,
    feedback_obs: Any = False,
    render_mode: Any = None,
    camera: Any = None,
    width: Any = 480,
    height: Any = 480,
) -> None:
    """Check the environment arguments that need no preset (types, choices, plain ranges).

    Raises:
        ValueError: naming the first bad argument, its value and what it must be.
    """
    from softventricle.envs.targets import TargetLoop
    from softventricle.models.physics.parameters import VentricleParams

    if coupling not in COUPLINGS:
        raise ValueError(f"coupling={coupling!r} is not valid; valid: {', '.join(COUPLINGS)}")
    if params is not None and not isinstance(params, dict | VentricleParams):
        raise ValueError(f"params={params!r} is not valid: must be a dict of NAME: VALUE overrides, a "
                         "VentricleParams or None")
    if target is not None and not isinstance(target, str | os.PathLike | TargetLoop):
        raise ValueError(f"target={target!r} is not valid: must be a library name, a CSV path, a TargetLoop or None")
    _mapping("randomize", randomize, "NAME: fraction")
    _mapping("weights", weights, "reward term: weight")
    for name, w in (weights or {}).items():
        if isinstance(w, bool) or not isinstance(w, Real):
            raise ValueError(f"weights[{name!r}]={w!r} is not a number")
    _number("control_dt", control_dt, unit="s")
    if physics_dt is not None:
        _number("physics_dt", physics_dt, unit="s")
    if tcpa_action not in TCPA_ACTIONS:
        raise ValueError(f"tcpa_action={tcpa_action!r} is not valid; valid: {', '.join(TCPA_ACTIONS)}")
    _number("I_max", I_max, unit="A")
    if isinstance(lookahead, bool) or not isinstance(lookahead, Integral):
        raise ValueError(f"lookahead={lookahead!r} is out of range: must be a whole number in [1, 32]")
    _number("lookahead_dt", lookahead_dt, unit="s")
    if targets_file is not None and not isinstance(targets_file, str | os.PathLike):
        raise ValueError(f"targets_file={targets_file!r} is not valid: must be a path or None")
    _flag("target_plant", target_plant)
    _flag("feedback_obs", feedback_obs)
    check_render_options(render_mode, camera, width, height)
