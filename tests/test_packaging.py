"""One namespaced distribution, and a reduced-order model that knows nothing of MuJoCo or RL."""

import subprocess
import sys

import pytest


def _run_outside(tmp_path, code: str) -> str:
    """Run Python code from a folder outside the repository (no repo folders on sys.path)."""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=True)
    return p.stdout.strip()


def test_only_softventricle_is_importable_from_outside_the_repo(tmp_path):
    out = _run_outside(tmp_path, "import importlib.util as u; "
                                 "print([u.find_spec(n) for n in ('models', 'scripts', 'envs', 'controllers')])")
    assert out == "[None, None, None, None]"
    assert _run_outside(tmp_path, "import softventricle.models.simulate as s; print(s.simulate.__name__)") == "simulate"


def test_reduced_order_physics_imports_no_mujoco_gymnasium_torch_or_rendering(tmp_path):
    modules = ["parameters", "tcpa_types", "actuation", "awk3", "solvers", "metrics", "wk3", "units", "simulate",
               "physics", "datafiles", "isometric", "identify", "design", "uncertainty", "scaleout"]
    code = ("import sys\n"
            + "".join(f"import softventricle.models.{m}\n" for m in modules)
            + "print(sorted(n for n in ('mujoco', 'gymnasium', 'torch', 'stable_baselines3', 'matplotlib', "
              "'imageio') if n in sys.modules))")
    assert _run_outside(tmp_path, code) == "[]"


def test_the_readme_python_example_runs():
    """README's Python blocks ("From Python", "Environments"), executed as written (a stale example fails here)."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    spaces = []
    for code in blocks:
        spaces.append({})
        exec(compile(code, "README.md", "exec"), spaces[-1])  # noqa: S102 - our own documentation
    python = next(ns for ns in spaces if "sim" in ns)
    assert python["sim"].readouts()["t"] == pytest.approx(30.0) and python["r"].metrics["SV"] > 0
    envs = next(ns for ns in spaces if "vec" in ns)
    assert envs["env"].observation_space.contains(envs["obs"]) and envs["vec"].num_envs == 1024
