"""The docs cover what the code offers, so a new option cannot ship undocumented.

Every option of every `coordbench` subcommand (walked from the CLI's own parser), every key of the
district schema (the fields of `DistrictConfig` and its nested dataclasses) and every option of
every registered controller (the fields of its config dataclass, nested option dataclasses
included) must appear, in backticks, in the first cell of a table row of the page that documents
it, under the heading that names it. Also: the README is the short front door (at most 250
lines, no date or commit outside its generated table) and its test command installs the extras
`.ci/run` installs.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import typing
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
TICKED = re.compile(r"`([^`]+)`")


# -- reading the Markdown ---------------------------------------------------------------------------

def _sections(page: str) -> list[tuple[str, int, list[str]]]:
    """(heading, level, lines) per heading of `page`; each section's lines run to the next heading
    of the same or a higher level, so they include its subsections. Fenced code is skipped."""
    lines = (DOCS / page).read_text(encoding="utf-8").splitlines()
    heads, fenced = [], False
    for i, line in enumerate(lines):
        if line.lstrip().startswith("```"):
            fenced = not fenced
        elif not fenced and (m := re.match(r"(#+)\s+(.*)", line)):
            heads.append((i, len(m.group(1)), m.group(2)))
    out = []
    for j, (i, level, text) in enumerate(heads):
        end = next((k for k, lv, _ in heads[j + 1:] if lv <= level), len(lines))
        out.append((text, level, lines[i + 1:end]))
    return out


def _row_names(lines: list[str]) -> set[str]:
    """The backticked names in the first cell of each table row: the whole token and its first
    word (`--presets FILE.yaml` gives `--presets FILE.yaml` and `--presets`)."""
    names = set()
    for line in lines:
        if not line.startswith("|") or re.match(r"\|[\s:|-]+\|?\s*$", line):
            continue
        first = re.split(r"(?<!\\)\|", line)[1]  # cells split at unescaped pipes (`a\|b` is one)
        for token in TICKED.findall(first):
            names.update({token.strip(), token.split()[0] if token.split() else token})
    return names


def _documented(pages: tuple[str, ...], names: set[str]) -> set[str]:
    """The table-row names under every heading (of `pages`) that names one of `names` in backticks."""
    found = set()
    for page in pages:
        for heading, _, lines in _sections(page):
            if set(TICKED.findall(heading)) & names:
                found |= _row_names(lines)
    return found


def _all_rows(page: str) -> set[str]:
    return _row_names((DOCS / page).read_text(encoding="utf-8").splitlines())


# -- the CLI ------------------------------------------------------------------------------------------

def _cli_parser() -> argparse.ArgumentParser:
    """`coordbench.cli.build_parser()`; failing that, the parser `main()` builds, caught as it parses."""
    from coordbench import cli

    build = getattr(cli, "build_parser", None)
    if callable(build):
        return build()

    class Caught(Exception):
        pass

    caught = {}

    def grab(self, *args, **kwargs):
        caught["parser"] = self
        raise Caught

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(argparse.ArgumentParser, "parse_args", grab)
        with pytest.raises(Caught):
            cli.main(["controllers"])
    return caught["parser"]


def _subcommands() -> dict[str, list[str]]:
    parser = _cli_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = {}
    for name, sub in subs.choices.items():
        options = []
        for action in sub._actions:
            strings = [s for s in action.option_strings if s not in ("-h", "--help")]
            if strings:
                options.append(max(strings, key=len))  # the long form
        out[name] = options
    return out


def test_every_cli_option_is_in_docs_cli():
    subcommands = _subcommands()
    assert {"run", "leaderboard", "evaluate", "controllers"} <= set(subcommands)
    missing = {}
    for name, options in subcommands.items():
        documented = _documented(("cli.md",), {f"coordbench {name}"})
        assert documented or not options, f"docs/cli.md has no section headed `coordbench {name}` with an options table"
        gap = [o for o in options if o not in documented]
        if gap:
            missing[name] = gap
    assert not missing, f"docs/cli.md lacks these options in its `coordbench SUBCOMMAND` tables: {missing}"


# -- districts ------------------------------------------------------------------------------------------

def _nested_dataclass(hint):
    """The dataclass inside a field's type (`PVModelConfig`, `tuple[BuildingConfig, ...]`,
    `Mapping[str, PeriodConfig]`), or None."""
    if dataclasses.is_dataclass(hint):
        return hint
    for arg in typing.get_args(hint):
        if dataclasses.is_dataclass(arg):
            return arg
    return None


def test_every_district_key_is_in_docs_districts():
    from coordbench.envs.district import DistrictConfig

    documented = _all_rows("districts.md")
    missing = []
    hints = typing.get_type_hints(DistrictConfig)
    for f in dataclasses.fields(DistrictConfig):
        if f.name not in documented:
            missing.append(f.name)
        nested = _nested_dataclass(hints[f.name])
        if nested is None:
            continue
        # buildings[].id, periods.<name>.start, pv_model.source
        pattern = re.compile(rf"{re.escape(f.name)}(\[\]|\.<\w+>)?\.(\w+)$")
        inner = {m.group(2) for name in documented if (m := pattern.match(name))}
        missing += [f"{f.name}.{g.name}" for g in dataclasses.fields(nested) if g.name not in inner]
    assert not missing, f"docs/districts.md lacks these district keys in its tables: {missing}"


# -- controllers ----------------------------------------------------------------------------------------

CONTROLLER_PAGES = ("controllers.md", "mpc.md")


def _shipped(spec) -> bool:
    """Controllers this repository ships: the built-in ones and the example plugin (when installed)."""
    module = spec.config_cls.__module__
    return module.startswith("coordbench.") or module == "coordbench_cem"


def _controllers() -> dict:
    from coordbench import registry

    return {name: spec for name, spec in registry.controllers().items() if _shipped(spec)}


def test_every_controller_option_is_in_docs_controllers():
    known = _controllers()
    bases = {name: spec for name, spec in known.items() if getattr(spec, "base", None) is None}
    configs = {spec.config_cls for spec in bases.values()}
    missing = {}
    for name, spec in known.items():
        # Its own section, its preset base's, or a registered ancestor's (hybrid: grouped's).
        owners = {name, getattr(spec, "base", None) or name}
        owners |= {n for n, b in bases.items() if b.config_cls in spec.config_cls.__mro__}
        documented = _documented(CONTROLLER_PAGES, owners)
        hints = typing.get_type_hints(spec.config_cls)
        gap = []
        for f in dataclasses.fields(spec.config_cls):
            if f.name not in documented:
                gap.append(f.name)
            nested = _nested_dataclass(hints.get(f.name))
            if nested is not None and nested not in configs:  # e.g. the MPC's weights, excitation
                gap += [f"{f.name}.{g.name}" for g in dataclasses.fields(nested)
                        if f"{f.name}.{g.name}" not in documented]
        if gap:
            missing[name] = gap
    assert not missing, ("docs/controllers.md and docs/mpc.md lack these options in the tables under the "
                         f"heading that names the controller: {missing}")


def test_every_controller_and_preset_is_named_in_docs_controllers():
    known = _controllers()
    documented = _all_rows("controllers.md") | _all_rows("mpc.md")
    missing = sorted(name for name in known if name not in documented)
    assert not missing, f"docs/controllers.md lists no table row for these controllers or presets: {missing}"
    presets = sorted(name for name, spec in known.items() if getattr(spec, "base", None) is not None)
    in_table = {n for heading, _, lines in _sections("controllers.md") if heading.strip() == "Presets"
                for n in _row_names(lines)}
    gap = [p for p in presets if p not in in_table]
    assert not gap, f"docs/controllers.md's Presets table lacks: {gap}"


# -- the README -------------------------------------------------------------------------------------------

def _readme() -> list[str]:
    return (ROOT / "README.md").read_text(encoding="utf-8").splitlines()


def test_readme_is_short_and_undated():
    lines = _readme()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines (at most 250: the rest belongs in docs/)"
    dated = re.compile(r"\b20\d\d-\d\d-\d\d\b|\b(?=[0-9a-f]*\d)(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b")
    inside, offending = False, []
    for i, line in enumerate(lines, 1):
        if "<!-- generated" in line:
            inside = True
        if not inside and dated.search(line):
            offending.append(f"{i}: {line.strip()[:80]}")
        if "<!-- end generated" in line:
            inside = False
    assert not offending, ("README.md names a date or a commit outside its generated table (dated facts go to "
                           f"docs/benchmarks.md or a study's NOTES.md): {offending}")


def test_readme_test_command_installs_what_ci_installs():
    extras = re.compile(r'-e\s+"?\.\[([\w,]+)\]"?')
    ci = extras.findall((ROOT / ".ci" / "run").read_text(encoding="utf-8"))
    tests = [line for line in _readme() if "pytest" in line and "pip install" in line]
    assert ci and tests, "no install line in .ci/run, or no install-and-pytest command in README.md"
    for line in tests:
        assert extras.findall(line) == ci[-1:], f"README's test command installs {extras.findall(line)}, .ci/run {ci}"


def test_docs_links_resolve():
    """Every relative link of the README and docs/ names a file that exists."""
    pages = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *DOCS.glob("*.md"), *ROOT.glob("benchmarks/study/*/NOTES.md")]
    broken = []
    for page in pages:
        if not page.is_file():
            continue
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text(encoding="utf-8")):
            if "://" in target or target.startswith("mailto:"):
                continue
            if not (page.parent / target).exists():
                broken.append(f"{page.relative_to(ROOT)} -> {target}")
    assert not broken, f"broken links: {broken}"
