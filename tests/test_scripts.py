"""Every script in benchmarks/ and examples/ runs at its smallest size, so none can rot unseen.

Each script declares its smallest run (`SMALLEST`, its arguments: `--district vermont3` (or
california3, for a script on both sides of the heat pump) and tiny
counts; `{tmp}` stands for a fresh folder) and, where it needs an optional extra, the modules it
needs (`SMALLEST_NEEDS`). The test runs it as a subprocess, as a user would, and checks the
tables it prints: a header, its separator, at least one data row, every row as wide as the
header, a number in every data row and no nan or inf anywhere. A Python file that is no script
(no `__main__` block) must be a plugin module, named as an entry point by the pyproject.toml
beside it; it is imported here and the controllers it registers run on vermont3.

The scripts are discovered by globbing, so a new or renamed script is covered without naming it here.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted({*ROOT.glob("benchmarks/*.py"), *ROOT.glob("examples/**/*.py")})


def _is_script(path: Path) -> bool:
    return any(isinstance(node, ast.If) and "__main__" in ast.unparse(node.test)
               for node in ast.parse(path.read_text()).body)


SCRIPTS = [p for p in FILES if _is_script(p)]
MODULES = [p for p in FILES if not _is_script(p)]


def _id(path: Path) -> str:
    return str(path.relative_to(ROOT))


def _constant(path: Path, name: str):
    """The literal value of the module-level assignment `name = ...` in `path`, or None."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
    return None


def _tables(text: str) -> list[list[list[str]]]:
    """The Markdown tables of `text`: runs of lines starting with '|', each as rows of cells."""
    tables, rows = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows:
            tables.append(rows)
            rows = []
    return tables


NUMBER = re.compile(r"[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?")
NOT_FINITE = re.compile(r"\b(nan|inf|infinity)\b", re.IGNORECASE)


def check_tables(stdout: str) -> list[list[list[str]]]:
    """Assert that `stdout` holds at least one well-formed table with finite numbers; returns them."""
    tables = _tables(stdout)
    assert tables, f"no table in the output:\n{stdout[-3000:]}"
    for rows in tables:
        head, sep, *data = rows + [[]] * max(0, 2 - len(rows))
        shown = "\n".join("| " + " | ".join(r) + " |" for r in rows)
        assert head and all(head) and not any(NUMBER.fullmatch(c) for c in head), f"no header row:\n{shown}"
        assert sep and all(re.fullmatch(r":?-{3,}:?", c) for c in sep) and len(sep) == len(head), \
            f"no separator row under the header:\n{shown}"
        assert data, f"a table without data rows:\n{shown}"
        for row in data:
            assert len(row) == len(head), f"a row of {len(row)} cells under a header of {len(head)}:\n{shown}"
            assert any(NUMBER.search(c) for c in row), f"a data row without a number: {row}"
            assert not any(NOT_FINITE.search(c) for c in row), f"a data row with a non-finite number: {row}"
    return tables


def test_the_table_check_refuses_what_it_should():
    good = "title\n\n| a | b [ms] |\n|---|---|\n| x | 1.5 |\n| y | 2e-3 (of 4) |\n"
    assert len(check_tables(good)) == 1
    head = "| a | b |\n|---|---|\n"
    for bad in ("no table here", head, "| a | b |\n| x | 1 |\n", "| 1 | 2 |\n|---|---|\n| x | 1 |\n",
                head + "| x | nan |", head + "| x | inf |", head + "| x | 1 | 2 |", head + "| x | - |"):
        with pytest.raises(AssertionError):
            check_tables(bad)


def test_every_file_is_a_script_or_a_plugin_module():
    assert {"benchmarks/leaderboard.py", "benchmarks/learner_throughput.py"} <= {_id(p) for p in SCRIPTS}
    for path in MODULES:
        pyproject = path.parent / "pyproject.toml"
        assert pyproject.is_file() and re.search(rf'=\s*"{re.escape(path.stem)}"', pyproject.read_text()), \
            f"{_id(path)} has no __main__ block and no pyproject.toml beside it naming it as an entry point"


# One script at a time on one xdist worker: several of them time things on both cores, start
# process pools or train, and together they take about 3 minutes.
@pytest.mark.xdist_group("scripts")
@pytest.mark.parametrize("path", SCRIPTS, ids=_id)
def test_script_runs_at_its_smallest_size(path, tmp_path, data_dir):
    args = _constant(path, "SMALLEST")
    assert isinstance(args, str), (f"{_id(path)}: declare its smallest run, SMALLEST = \"--district vermont3 ...\" "
                                   "(tests/test_scripts.py runs it)")
    # the smallest districts: vermont3, or california3 for what needs both sides of the heat pump
    assert re.search(r"--districts? (vermont3|california3)( |$)", args), \
        f"{_id(path)}: SMALLEST runs on another district than vermont3 (or california3)"
    for module in _constant(path, "SMALLEST_NEEDS") or ():
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"{_id(path)} needs {module}")
    argv = shlex.split(args.format(tmp=tmp_path))
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(path), *argv], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, f"{_id(path)} {args} exited {proc.returncode}:\n{proc.stderr[-4000:]}"
    check_tables(proc.stdout)


@pytest.mark.xdist_group("scripts")
@pytest.mark.parametrize("path", MODULES, ids=_id)
def test_plugin_module_registers_controllers_that_run(path, tmp_path, monkeypatch, data_dir, tiny_budget):
    """A plugin module imported in this process (not installed): every controller it registers
    runs on vermont3 (3 training episodes for a learner) with finite metrics and, for a learner,
    one training record row per episode."""
    import pandas as pd

    from coordbench import registry
    from coordbench.runner import RunConfig, run

    before = registry.controllers()  # the built-ins, presets and installed plugins, loaded now
    # What the module registers is gone when the test ends (and an installed copy of it is set aside).
    monkeypatch.setattr(registry, "_REGISTRY", {k: s for k, s in before.items()
                                                if s.config_cls.__module__ != path.stem})
    name = f"_test_scripts_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, name, module)
    spec.loader.exec_module(module)
    new = sorted(set(registry.controllers()) - set(before))
    assert new, f"{_id(path)} registers no controller"
    budget = tiny_budget(3)
    for controller in new:
        out = tmp_path / controller
        metrics = run(RunConfig(controller=controller, district="vermont3", budget=budget), out)
        for period in ("train", "test"):
            values = [metrics[period][k] for k in ("nmbe", "cvrmse", "exceedance_pct", "discomfort_kh")]
            assert np.isfinite(values).all(), (controller, period, values)
        if registry.get(controller).learns:
            history = pd.read_csv(out / "training" / "training.csv")
            assert len(history) == 3 and np.isfinite(history["return"]).all()
