"""The wheel and a third-party plugin, installed into a fresh virtual environment.

Heavy dependencies are not reinstalled: the fresh venv sees this environment's
site-packages through a .pth file (the "system site-packages" of the issue), while
tactilekit itself and the example plugin come only from what is installed there.
"""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "tactilekit-pincer"

pytestmark = pytest.mark.slow


def _run(*cmd, **kw):
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert res.returncode == 0, f"{cmd} failed:\n{res.stdout}\n{res.stderr}"
    return res


@pytest.fixture(scope="module")
def fresh_env(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pkg")
    src = tmp / "src"
    # Build from a copy so the test never writes build/ or egg-info into the checkout.
    anywhere = shutil.ignore_patterns(".venv", ".git", "build", "dist", "*.egg-info", "__pycache__")
    # Top-level work folders only: tactilekit/data/ is a package and must ship.
    top_level = {"runs", "data", "examples"}

    def ignore(path: str, names: list[str]) -> set[str]:
        skip = set(anywhere(path, names))
        return skip | (top_level & set(names) if Path(path) == ROOT else set())

    shutil.copytree(ROOT, src, ignore=ignore)
    _run(
        sys.executable,
        "-m",
        "build",
        "--wheel",
        "--no-isolation",
        "--outdir",
        str(tmp / "dist"),
        str(src),
    )
    wheel = next((tmp / "dist").glob("tactilekit-*.whl"))
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(
        _run(
            str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"
        ).stdout.strip()
    )
    # Our dependencies without our own editable install (whose finder lives in a .pth
    # file that a plain path entry does not execute).
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    pip = [
        sys.executable,
        "-m",
        "pip",
        "--python",
        str(py),
        "install",
        "-q",
        "--no-deps",
        "--no-build-isolation",
    ]
    _run(*pip, str(wheel))
    return env_dir, wheel, pip


def _plugins(env_dir, **env):
    e = _clean_env(**env)
    out = _run(
        str(env_dir / "bin" / "tactilekit"), "plugins", "list", "--json", env=e, cwd=env_dir
    ).stdout
    return json.loads(out)


def test_wheel_ships_plugins_under_own_name(fresh_env):
    import zipfile

    _, wheel, _ = fresh_env
    names = zipfile.ZipFile(wheel).namelist()
    assert any(n.startswith("tactilekit_plugins/planners/ompl.py") for n in names)
    for name in ("spvd-noise", "spvd-primitives"):  # the default, and the prior-seeded
        weights = ROOT / f"plugins/completers/spvd/weights/{name}.safetensors"
        if weights.exists():  # the trained models ship inside the wheel
            assert f"tactilekit_plugins/completers/spvd/weights/{name}.safetensors" in names
    assert not any(n.startswith("plugins/") for n in names)
    ep = next(n for n in names if n.endswith("entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(ep).decode()
    assert "[tactilekit]" in text and "[pytest11]" in text


def test_wheel_install_lists_builtins(fresh_env):
    env_dir, _, _ = fresh_env
    data = _plugins(env_dir)
    names = {(p["kind"], p["name"]) for p in data["plugins"]}
    assert ("planner", "ompl") in names
    assert data["broken"] == []
    where = _run(
        str(env_dir / "bin" / "python"),
        "-c",
        "import tactilekit_plugins, tactilekit; print(tactilekit_plugins.__file__);"
        "print(tactilekit.__file__)",
        cwd=env_dir,
    ).stdout.split()
    assert all(str(env_dir) in w for w in where), where


def _clean_env(**env):
    e = {**os.environ, "PYTHONNOUSERSITE": "1", "OMP_WAIT_POLICY": "PASSIVE", **env}
    e.pop("PYTHONPATH", None)
    return e


def _source_modules(root: Path, package: str) -> set[str]:
    """Every importable module under ``root``, named as the wheel installs it."""
    mods = set()
    for path in root.rglob("*.py"):
        rel = path.relative_to(root).with_suffix("")
        parts = [package, *rel.parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts[-1] == "__main__":
            continue
        mods.add(".".join(parts))
    return mods


def test_wheel_imports_every_module(fresh_env):
    """Every source module ships: a directory without __init__.py once fell out of it."""
    env_dir, _, _ = fresh_env
    expected = _source_modules(ROOT / "tactilekit", "tactilekit") | _source_modules(
        ROOT / "plugins", "tactilekit_plugins"
    )
    script = (
        "import importlib, json, sys\n"
        "bad = {}\n"
        "for m in json.loads(sys.argv[1]):\n"
        "    try:\n"
        "        importlib.import_module(m)\n"
        "    except Exception as exc:\n"
        "        bad[m] = f'{type(exc).__name__}: {exc}'\n"
        "print(json.dumps(bad))\n"
    )
    out = _run(
        str(env_dir / "bin" / "python"),
        "-c",
        script,
        json.dumps(sorted(expected)),
        env=_clean_env(),
        cwd=env_dir,
    ).stdout
    assert json.loads(out.strip().splitlines()[-1]) == {}


def test_wheel_explores_outside_the_checkout(fresh_env, tmp_path):
    """The README's main job, shortened, from the installed wheel in a foreign directory."""
    env_dir, _, _ = fresh_env
    work = tmp_path / "elsewhere"
    work.mkdir()
    res = _run(
        str(env_dir / "bin" / "tactilekit"),
        "explore",
        "--gripper",
        "inspire",
        "--mode",
        "rolling",
        "--max-interactions",
        "2",
        "--json",
        env=_clean_env(),
        cwd=work,
    )
    summary = json.loads(res.stdout)
    assert summary["interactions"] == 2, summary
    for name in ("episode.mcap", "summary.json", "episode.png"):
        assert (work / "runs" / "explore" / name).stat().st_size > 0


def test_example_plugin_listed_beside_builtins(fresh_env, tmp_path):
    env_dir, _, pip = fresh_env
    shutil.copytree(EXAMPLE, tmp_path / "pincer")
    _run(*pip, str(tmp_path / "pincer"))
    data = _plugins(env_dir)
    by_name = {p["name"]: p for p in data["plugins"]}
    assert by_name["pincer"]["distribution"] == "tactilekit-pincer"
    assert by_name["ompl"]["distribution"] == "tactilekit"
    # The example's own tests pass against the installed tactilekit (conformance suite
    # and the pytest11 fixtures).
    res = subprocess.run(
        [
            str(env_dir / "bin" / "python"),
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            str(tmp_path / "pincer" / "tests"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONNOUSERSITE": "1"},
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 passed" in res.stdout
