"""The CLI's help and habits: every option has help and shows its default, no markup, the documented options
exist, diagnostics go through logging on stderr (-q / -v) while results stay on stdout."""

from __future__ import annotations

import argparse
import logging
import re
from pathlib import Path

import pytest

from diffbot_mj import cli
from diffbot_mj.cli import _main as cli_main

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: reStructuredText / Sphinx markup that must not reach a terminal
MARKUP = re.compile(r"``|:(class|func|meth|mod|attr|data|exc|ref):`|\.\. \w+::")


def _parsers(ap: argparse.ArgumentParser, path=("diffbot",)):
    yield path, ap
    for a in ap._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                yield from _parsers(sp, path + (name,))


PARSERS = dict((" ".join(k), v) for k, v in _parsers(cli.build_parser()))


def _shows_default(action: argparse.Action) -> bool:
    """Whether an option has a default worth showing (not a flag, a counter, a required option or None)."""
    d = action.default
    return not (action.required or d is None or d is False or d is argparse.SUPPRESS or d == []
                or isinstance(action, (argparse._HelpAction, argparse._CountAction)))


def test_every_command_is_walked():
    assert {"diffbot simulate", "diffbot compare", "diffbot sweep", "diffbot identify", "diffbot run-all",
            "diffbot recover"} <= set(PARSERS)


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_every_option_has_help_and_its_default(name, capsys):
    ap = PARSERS[name]
    text = ap.format_help()
    assert not MARKUP.search(text), f"{name} --help shows markup: {MARKUP.search(text).group(0)!r}"
    assert name == "diffbot" or ap.description, f"{name} --help has no description"
    # argparse wraps at hyphens too ("diffbot-" / "mj[drake]"), at a column that depends on the other options
    flat = re.sub(r"-\s+", "-", re.sub(r"\s+", " ", text))
    for a in ap._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        what = "/".join(a.option_strings) or a.dest
        assert a.help and a.help.strip(), f"{name}: {what} has no help"
        if not _shows_default(a):
            continue
        # the option's own block of the help, as --help prints it
        entry = re.sub(r"-\s+", "-", " ".join(ap._get_formatter()._format_action(a).split()))
        assert entry in flat
        assert "default" in entry, f"{name}: {what} has default {a.default!r} but its help does not say it: {entry}"
        shown = f"{a.default:g}" if isinstance(a.default, float) else str(a.default)
        assert shown in entry or "default:" in entry, f"{name}: {what}: the help does not show {shown!r}: {entry}"


def test_help_exits_0_without_a_traceback(capsys):
    for name in PARSERS:
        argv = name.split()[1:] + ["--help"]
        assert cli.main(argv) == 0, name
    out = capsys.readouterr()
    assert "Traceback" not in out.out + out.err


def _documented_command_lines():
    """(file, line, command, options) of every ``diffbot CMD ...`` command line in the README and docs/."""
    for path in DOCS:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for m in re.finditer(r"\bdiffbot\s+([a-z][a-z-]+)((?:\s+[^\s`|;#]+)*)", line):
                cmd, rest = m.group(1), m.group(2)
                if f"diffbot {cmd}" not in PARSERS:
                    continue
                yield path.name, n, cmd, re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", rest)


def test_documented_options_exist():
    """Every --option on a documented ``diffbot CMD`` line is an option of CMD (or a global one); every option
    of a documented ``benchmarks/*.py`` line is in that script."""
    global_opts = {o for a in PARSERS["diffbot"]._actions for o in a.option_strings}
    seen = 0
    for fname, n, cmd, opts in _documented_command_lines():
        known = global_opts | {o for a in PARSERS[f"diffbot {cmd}"]._actions for o in a.option_strings}
        for o in opts:
            seen += 1
            assert o in known, f"{fname}:{n}: 'diffbot {cmd} ... {o}': {cmd} has no option {o}"
    assert seen > 20, "the walk found the documented command lines"
    for path in DOCS:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for m in re.finditer(r"(benchmarks/\w+\.py)((?:\s+[^\s`|;#]+)*)", line):
                src = (ROOT / m.group(1)).read_text()
                for o in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", m.group(2)):
                    assert f'"{o}"' in src, f"{path.name}:{n}: {m.group(1)} has no option {o}"


def test_every_backticked_option_in_the_docs_exists():
    """An option named in running text (`--name`) is an option of some diffbot command or a documented benchmark's."""
    every = {o for ap in PARSERS.values() for a in ap._actions for o in a.option_strings}
    bench = "".join(p.read_text() for p in (ROOT / "benchmarks").glob("*.py"))
    for path in DOCS:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for o in re.findall(r"`(--[a-z][a-z0-9-]*)", line):
                assert o in every or f'"{o}"' in bench, f"{path.name}:{n}: `{o}` is no option of diffbot"


# ---------------------------------------------------------------------------- logging


@pytest.mark.parametrize("flags, shown", [([], {"INFO", "WARNING"}), (["-q"], {"WARNING"}),
                                          (["-v"], {"DEBUG", "INFO", "WARNING"})])
def test_diagnostics_on_stderr_at_the_chosen_level(monkeypatch, capsys, flags, shown):
    def fake(args):
        log = logging.getLogger("diffbot_mj.test")
        for level in ("DEBUG", "INFO", "WARNING"):
            log.log(getattr(logging, level), "diag %s", level)
        print("the result")
        return 0

    ap = cli.build_parser()
    monkeypatch.setattr(cli_main, "build_parser", lambda: ap)      # main looks it up in its own module
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    sub.choices["params"].set_defaults(fn=fake)
    assert cli.main(flags + ["params"]) == 0
    out = capsys.readouterr()
    assert out.out == "the result\n"
    for level in ("DEBUG", "INFO", "WARNING"):
        assert (f"diffbot: diag {level}" in out.err) == (level in shown), (flags, level, out.err)


def test_q_and_v_exclude_each_other(capsys):
    assert cli.main(["-q", "-v", "params"]) == 2
    assert "not allowed with" in capsys.readouterr().err
