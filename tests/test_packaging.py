"""Everything a user runs comes from the installed package: every subpackage is listed in
pyproject.toml, and the data files the code reads are package data."""

import os

import tomllib

ROOT = os.path.join(os.path.dirname(__file__), "..")


def _setuptools():
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        return tomllib.load(f)["tool"]["setuptools"]


def test_every_subpackage_is_packaged():
    listed = set(_setuptools()["packages"])
    found = set()
    for folder, _, files in os.walk(os.path.join(ROOT, "lmpc_jax")):
        if "__init__.py" in files and "__pycache__" not in folder:
            rel = os.path.relpath(folder, ROOT)
            found.add(rel.replace(os.sep, "."))
    assert found <= listed, sorted(found - listed)


def test_presets_models_and_policies_are_package_data():
    data = _setuptools()["package-data"]
    assert "presets/*.json" in data["lmpc_jax.world"]
    assert "*.xml" in data["lmpc_jax.mjcf"] and "*.json" in data["lmpc_jax.policies"]
    presets = os.listdir(os.path.join(ROOT, "lmpc_jax", "world", "presets"))
    assert {"none.json", "moderate.json", "hard.json"} <= set(presets)
