"""What `pip install .` ships: every package of the tree, and the configs as package data."""

import tomllib

from conftest import ROOT


def test_pyproject_lists_every_package_and_ships_the_configs():
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for top in ("iris_common", "iris_vision", "landmark")
               for p in (ROOT / top).rglob("__init__.py")}
    config_dirs = {"iris_vision.configs." + d.name for d in (ROOT / "configs").iterdir() if d.is_dir()}
    assert set(setuptools["packages"]) == on_disk | {"iris_vision.configs"} | config_dirs
    assert setuptools["package-dir"] == {"iris_vision.configs": "configs"}
    assert set(setuptools["package-data"]) == {"iris_vision.configs"} | config_dirs
