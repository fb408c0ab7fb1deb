"""ugm as a user gets it: a wheel built from this checkout, installed without ``-e`` into a fresh
directory outside it, its console scripts run from an empty directory. The configs come from
inside the package; what a run writes lands under the current directory, never in the install.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ugm.garments import FORMAT_VERSION

REPO = Path(__file__).resolve().parents[1]
PYTHON = Path(sys.executable)


def pip_install(source: Path, target: Path, work: Path) -> Path:
    """Builds ``source`` (a copy, so the checkout gets no build files) into a wheel and installs
    it with ``pip install --no-deps --target``; returns the wheel."""
    copy = work / f"{source.name}-src"
    shutil.copytree(source, copy, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    wheels = work / "wheels"
    pip = [str(PYTHON), "-m", "pip", "--disable-pip-version-check"]
    subprocess.run(
        [*pip, "wheel", "--quiet", "--no-deps", "--no-index", "--no-build-isolation",
         "-w", str(wheels), str(copy)],
        check=True, cwd=work,
    )  # fmt: skip
    (wheel,) = wheels.glob(f"{source.name.replace('-', '_')}-*.whl")
    subprocess.run(
        [*pip, "install", "--quiet", "--no-deps", "--no-index", "--target", str(target),
         str(wheel)],
        check=True, cwd=work,
    )  # fmt: skip
    return wheel


def checkout_only(work: Path) -> Path:
    """What a source distribution of ugm holds: pyproject.toml, README.md and src/."""
    tree = work / "ugm"
    tree.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, tree / name)
    shutil.copytree(REPO / "src", tree / "src", ignore=shutil.ignore_patterns("__pycache__"))
    return tree


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """ugm and the example plugin, each installed from its wheel into one fresh directory."""
    work = tmp_path_factory.mktemp("install")
    target = work / "site"
    pip_install(checkout_only(work), target, work)
    pip_install(REPO / "plugins" / "ugm-fold-example", target, work)
    return target


def files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if "__pycache__" not in p.parts}


def run(installed: Path, cwd: Path, script: str, *args: str, timeout: float = 300):
    """``script`` of the install, run in ``cwd`` with only the install on PYTHONPATH (the
    environment's editable ugm, if any, comes after it) and no UGM_* variables."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("UGM_")}
    env["PYTHONPATH"] = str(installed)
    out = subprocess.run(
        [str(installed / "bin" / script), *args],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip
    assert out.returncode == 0, f"{script} {args}: {out.stdout[-3000:]}{out.stderr[-3000:]}"
    return out.stdout


def test_wheel_ships_the_configs(installed):
    conf = installed / "ugm" / "conf"
    shipped = {str(p.relative_to(conf)) for p in conf.rglob("*.yaml")}
    source = REPO / "src" / "ugm" / "conf"
    in_checkout = {str(p.relative_to(source)) for p in source.rglob("*.yaml")}
    assert shipped == in_checkout and "train.yaml" in shipped and "sim/cpu.yaml" in shipped
    assert (installed / "hydra_plugins" / "ugm_conf" / "__init__.py").is_file()
    assert (installed / "ugm_fold_example" / "conf" / "task" / "diagonal.yaml").is_file()


def test_console_scripts_run_from_an_empty_directory(installed, tmp_path):
    """``ugm-tasks``, ``ugm-train --cfg job``, ``ugm-act --cfg job`` and a demonstration
    recorded in the simulator, from an empty directory: the imported ugm is the installed one,
    the outputs land under the directory and nothing is written into the install."""
    before = files(installed)
    where = subprocess.run(
        [str(PYTHON), "-c", "import ugm.conf; print(ugm.conf.CONF_DIR)"],
        cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(installed)},
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    assert Path(where) == (installed / "ugm" / "conf").resolve()

    listing = run(installed, tmp_path, "ugm-tasks")
    assert "fold.thirds" in listing and "fold.diagonal" in listing and "unfold" in listing
    job = run(installed, tmp_path, "ugm-train", "category=tops", "experiment=cpu", "--cfg", "job")
    assert "profile: cpu" in job and "resolution: tiny" in job and "name: tops" in job
    act = run(installed, tmp_path, "ugm-act", "cloud=scan.ply", "ckpt=model.ckpt", "--cfg", "job")
    assert "cloud: scan.ply" in act and "min_height: 0.003" in act
    assert not list(tmp_path.iterdir()), "--cfg job writes nothing"

    out = run(installed, tmp_path, "ugm-demo", "task=fold", "strategy=left-right",
              "experiment=smoke", "observe_points=1000")  # fmt: skip
    demo = tmp_path / "data" / "demos" / "fold.left-right" / "tops-tiny-gap0.008-1shot.npz"
    assert demo.is_file() and demo.with_suffix(".png").is_file(), out
    garments = tmp_path / "data" / "garments" / f"tops-tiny-gap0.008-v{FORMAT_VERSION}"
    assert (garments / "set.json").is_file()
    assert list((tmp_path / "outputs" / "demo").glob("fold.left-right/tops/*/.hydra/config.yaml"))
    assert files(installed) == before, "a run wrote into the install"


def test_plugin_config_joins_the_search_path(installed, tmp_path):
    """The example plugin's own ``task/diagonal.yaml`` is found through the entry-point group
    ``ugm.conf``, after ugm's configs."""
    info = run(installed, tmp_path, "ugm-evaluate", "--info", "searchpath")
    rows = [line for line in info.splitlines() if "pkg://" in line]
    paths = [line.split("|")[2].strip() for line in rows]
    assert paths.index("pkg://ugm.conf") < paths.index("pkg://ugm_fold_example.conf"), info
    job = run(installed, tmp_path, "ugm-evaluate", "task=diagonal", "--cfg", "job")
    assert "name: fold.diagonal" in job and "keypoint_bar: 0.08" in job
