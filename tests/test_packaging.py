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
    code = "import softventricle.models.physics.simulate as s; print(s.simulate.__name__)"
    assert _run_outside(tmp_path, code) == "simulate"


def test_reduced_order_physics_imports_no_mujoco_gymnasium_torch_or_rendering(tmp_path):
    modules = [f"physics.{m}" for m in ("parameters", "tcpa_types", "actuation", "awk3", "solvers", "metrics", "wk3",
                                         "units", "simulate", "limits", "interface")]
    modules += ["physics", "datafiles"] + [f"design.{m}" for m in ("isometric", "identify", "design", "uncertainty",
                                                                   "scaleout")]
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


ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def test_the_version_is_written_once_and_printed(capsys):
    """`ventricle --version` exited 2, and the version was written twice."""
    import importlib.metadata
    import tomllib

    import softventricle
    from softventricle.scripts.cli import main

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert importlib.metadata.version("softventricle") == softventricle.__version__
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out == f"ventricle {softventricle.__version__}\n"


def test_the_metadata_is_complete():
    """`license = "MIT"` with no LICENSE file; no classifiers or authors."""
    import importlib.metadata

    meta = importlib.metadata.metadata("softventricle")
    assert meta["License-Expression"] == "MIT" and "Permission is hereby granted" in (ROOT / "LICENSE").read_text()
    assert meta["License-File"] == "LICENSE"
    assert meta["Author"] or meta["Author-email"]
    classifiers = meta.get_all("Classifier")
    assert "Programming Language :: Python :: 3.11" in classifiers and "Topic :: Scientific/Engineering" in classifiers


def test_run_leftovers_are_not_committed():
    """MUJOCO_LOG.TXT, a NaN warning from an old run, was committed and not ignored."""
    ignored = (ROOT / ".gitignore").read_text().split()
    assert "MUJOCO_LOG.TXT" in ignored and "dist/" in ignored
    tracked = subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=ROOT).stdout.split()
    assert "MUJOCO_LOG.TXT" not in tracked


@pytest.mark.slow  # builds an sdist (a few seconds)
def test_the_sdist_carries_what_make_test_needs(tmp_path):
    """The sdist lacked docs/, constraints/, the Makefile and tests/conftest.py."""
    import tarfile

    subprocess.run([sys.executable, "-m", "build", "--sdist", "--no-isolation", "--outdir", str(tmp_path), str(ROOT)],
                   check=True, capture_output=True, text=True)
    [sdist] = tmp_path.glob("softventricle-*.tar.gz")
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    needed = {"Makefile", "LICENSE", "README.md", "pyproject.toml", "constraints/tested.txt", "constraints/floors.txt",
              ".ci/run", "envs/data/targets.json", "controllers/policies/tcpa-ppo.zip"}
    needed |= {str(p.relative_to(ROOT)) for p in (ROOT / "tests").glob("*.py")}
    needed |= {str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("*") if p.is_file()}
    if (ROOT / ".git").exists():  # in a checkout: every tracked file (in an unpacked sdist there is no git)
        needed |= set(subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=ROOT).stdout.split())
    assert needed <= names, sorted(needed - names)
