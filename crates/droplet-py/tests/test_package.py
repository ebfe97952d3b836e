"""The package as installed: stubs and docstrings for every public name, py.typed."""

import ast
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

import droplet
import droplet._droplet as ext
from conftest import REPO

PACKAGE = Path(droplet.__file__).parent


def stub_tree():
    return ast.parse((PACKAGE / "_droplet.pyi").read_text())


def stub_members():
    """{class name: member names} and the module-level names of the stub."""
    classes, names = {}, set()
    for node in stub_tree().body:
        if isinstance(node, ast.ClassDef):
            classes[node.name] = {
                n.name if isinstance(n, ast.FunctionDef) else n.target.id
                for n in node.body
                if isinstance(n, (ast.FunctionDef, ast.AnnAssign))
            }
            names.add(node.name)
        elif isinstance(node, ast.FunctionDef):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign):
            names.add(node.target.id)
    return classes, names


def public(obj):
    return {n for n in dir(obj) if not n.startswith("_")}


def test_the_package_is_typed():
    assert (PACKAGE / "py.typed").exists()
    assert (PACKAGE / "_droplet.pyi").exists()


def test_every_public_name_is_exported_and_in_the_stubs():
    classes, names = stub_members()
    assert set(droplet.__all__) == public(ext) | {"__version__"}
    assert public(ext) <= names
    for cls in [droplet.Scene, droplet.Simulation, droplet.StepReport, droplet.Mesh]:
        assert public(cls) <= classes[cls.__name__], cls.__name__
    for cls in [droplet.SceneError, droplet.BlowUp]:
        assert public(cls) - public(Exception) == set()  # attributes are set per instance
    assert classes["SceneError"] >= {"file", "line", "key", "message"}
    assert classes["BlowUp"] >= {"step", "time", "particle", "what", "cause"}


def test_every_public_name_has_a_docstring():
    for name in droplet.__all__:
        obj = getattr(droplet, name)
        if inspect.isclass(obj) or callable(obj):
            assert obj.__doc__, name
        if inspect.isclass(obj):
            for member in public(obj) - public(Exception):
                assert getattr(obj, member).__doc__, f"{name}.{member}"


def test_exceptions_live_in_the_package():
    assert droplet.SceneError.__module__ == "droplet"
    assert issubclass(droplet.SceneError, ValueError)
    assert issubclass(droplet.BlowUp, RuntimeError)


def test_martin_and_moyce_is_the_engines_table():
    table = droplet.MARTIN_MOYCE_FRONT
    assert len(table) == 15 and table[0] == (0.41, 1.11) and table[-1] == (3.33, 4.11)
    assert all(t1 < t2 and z1 < z2 for (t1, z1), (t2, z2) in zip(table, table[1:]))


def test_the_stubs_match_the_module_and_type_the_example(tmp_path):
    """mypy's stubtest compares the stubs with the module at run time (names, signatures,
    properties); mypy then checks the example and the progress bar against them."""
    pytest.importorskip("mypy")
    stubtest = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "droplet._droplet"],
        capture_output=True,
        text=True,
    )
    assert stubtest.returncode == 0, stubtest.stdout + stubtest.stderr
    cache = tmp_path / "mypy_cache"
    for target in [[str(REPO / "examples" / "python" / "dam_break_front.py")], ["-p", "droplet"]]:
        checked = subprocess.run(
            [sys.executable, "-m", "mypy", "--ignore-missing-imports", "--cache-dir", str(cache)]
            + target,
            capture_output=True,
            text=True,
        )
        assert checked.returncode == 0, checked.stdout + checked.stderr
