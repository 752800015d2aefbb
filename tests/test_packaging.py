"""What `pip install .` ships: every package of the tree, and the configs as package data."""

import tomllib

from conftest import ROOT


def test_pyproject_lists_every_package_and_ships_the_configs():
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for top in ("iris_common", "iris_vision", "landmark")
               for p in (ROOT / top).rglob("__init__.py")}
    assert set(setuptools["packages"]) == on_disk | {"iris_vision.configs"}
    assert setuptools["package-dir"] == {"iris_vision.configs": "configs"}
    assert {p.parent.name for p in (ROOT / "configs").glob("*/*.yaml")} <= {"iris", "landmark", "experiments"}
