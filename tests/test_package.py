"""The distribution installs one top-level package, `coordbench`, whatever a user's own folders are called."""

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_has_one_top_level_package(tmp_path):
    # Built from a copy: an in-tree build would leave build/ in the checkout.
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "build", "results", "runs", "*.egg-info",
                                                             "__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(src)],
                   check=True, capture_output=True)
    (wheel,) = tmp_path.glob("coordbench-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        (top_level,) = [n for n in names if n.endswith(".dist-info/top_level.txt")]
        assert z.read(top_level).decode().split() == ["coordbench"]
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"coordbench"}
    for module in ("coordbench/envs/parallel_env.py", "coordbench/agents/isac.py", "coordbench/mpc/qp.py",
                   "coordbench/envs/districts/vermont25.yaml", "coordbench/envs/districts/vermont3.yaml",
                   "coordbench/envs/districts/vermont25_summer.yaml", "coordbench/envs/districts/vermont3_summer.yaml"):
        assert module in names


def test_users_own_agents_and_envs_folders_do_not_shadow_coordbench(tmp_path):
    # RL projects often have agents/ and envs/ packages of their own, first on sys.path.
    for name in ("agents", "envs", "mpc"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text("MINE = True\n")
    code = ("import agents, envs, mpc; from coordbench import registry; "
            "assert agents.MINE and envs.MINE and mpc.MINE; "
            "print(','.join(sorted(registry.controllers())))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True, capture_output=True, text=True)
    assert {"rbc", "mpc", "isac", "mappo", "hybrid"} <= set(out.stdout.strip().split(","))


def test_sources_import_subpackages_through_coordbench():
    # `import envs` would work from the repository root only, not from an installed wheel.
    bad = []
    for path in ROOT.rglob("*.py"):
        if ".venv" in path.parts or "build" in path.parts:
            continue
        for i, line in enumerate(path.read_text().splitlines(), 1):
            s = line.strip()
            if re.match(r"(import|from) (envs|agents|mpc)\b(?!_)", s):
                bad.append(f"{path.relative_to(ROOT)}:{i}: {s}")
    assert bad == []
