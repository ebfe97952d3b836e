"""examples/python/dam_break_front.py runs (its quick scene, a short stretch, no plot)."""

import csv
import importlib.util

from conftest import REPO


def load_example():
    path = REPO / "examples" / "python" / "dam_break_front.py"
    spec = importlib.util.spec_from_file_location("dam_break_front", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_dam_break_example_writes_the_front(tmp_path, capsys):
    example = load_example()
    out = tmp_path / "front"
    assert example.main(["--quick", "--t-end", "0.6", "--no-plot", "--no-progress", "--threads", "2", "--out", str(out)]) == 0
    with open(out.with_suffix(".csv")) as f:
        rows = [(float(r["T"]), float(r["Z"])) for r in csv.DictReader(f)]
    t = [r[0] for r in rows]
    z = [r[1] for r in rows]
    assert t[0] == 0.0 and t[-1] >= 0.6 - 1e-3 and len(rows) == 13
    # The column starts a (less half a spacing) wide and its front only advances.
    assert 0.9 < z[0] <= 1.0
    assert all(b >= a - 1e-6 for a, b in zip(z, z[1:]))
    assert z[-1] > z[0]
    assert "Martin & Moyce" in capsys.readouterr().out
