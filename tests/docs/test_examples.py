"""The manual's examples: every ``motioncard`` command the README and the manual show is one the
command line accepts (parsed by the real parser, placeholders standing in for files), and the ones
that need no bus, no emulator and no long run are run and must succeed."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from motioncard.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
FENCE = re.compile(r"```\w*\n(.*?)```", re.S)
SPAN = re.compile(r"`(motioncard [^`]+)`")
NOTATION = re.compile(r"[\[\]|]|\.\.\.")          # usage notation ("[--profile card|cia402]", "LOG..."), no command


def _examples(inline: bool) -> list[tuple[str, str]]:
    """(page, command line) of every example that starts with ``motioncard``: the lines of code blocks
    (whole commands), or the inline spans of the text (``inline``: they may name a command or an
    option without its value, as in `motioncard design --dob-order`)."""
    out = []
    for page in PAGES:
        if "_build" in page.parts:
            continue
        text = page.read_text(encoding="utf-8")
        if inline:
            lines = [" ".join(span.split()) for span in SPAN.findall(text)]
        else:
            lines = [line for block in FENCE.findall(text) for line in block.splitlines()]
        for line in lines:
            line = re.sub(r"^\s*(\.venv/bin/)?", "", line)
            if re.match(r"motioncard (?!:)", line) and not NOTATION.search(line):
                out.append((page.name, line))
    return sorted(set(out))


def _argv(line: str) -> list[str]:
    """The arguments of an example line: its comment and output redirection dropped."""
    words = shlex.split(line, comments=True)
    if ">" in words:
        words = words[:words.index(">")]
    return words[1:]


EXAMPLES = _examples(inline=False)
MENTIONS = _examples(inline=True)


def _subcommands() -> dict:
    """The parser of each subcommand, by name."""
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sub.choices


def test_the_pages_show_examples_of_most_commands():
    shown = {_argv(line)[0] for _, line in EXAMPLES + MENTIONS if _argv(line)}
    assert len(EXAMPLES) >= 20 and len(MENTIONS) > 50 and len(shown) >= 15, sorted(shown)


@pytest.mark.parametrize("page, line", MENTIONS, ids=[f"{p}:{line[:60]}" for p, line in MENTIONS])
def test_every_command_and_option_the_text_names_exists(page, line):
    argv = _argv(line)
    commands = _subcommands()
    if argv[0].startswith("-"):                       # `motioncard --help`
        assert argv[0] in build_parser()._option_string_actions, f"{page}: `{line}`"
        return
    assert argv[0] in commands, f"{page}: `{line}`: no command {argv[0]!r}"
    options = commands[argv[0]]._option_string_actions
    for word in argv[1:]:
        if word.startswith("-") and not re.fullmatch(r"-\d.*", word):     # not a negative number
            assert word.split("=")[0] in options, f"{page}: `{line}`: {argv[0]} has no option {word}"


@pytest.mark.parametrize("page, line", EXAMPLES, ids=[f"{p}:{line[:60]}" for p, line in EXAMPLES])
def test_every_example_is_a_command_line_the_parser_accepts(page, line, capsys):
    argv = _argv(line)
    try:
        build_parser().parse_args(argv)
    except SystemExit as stop:                       # argparse's way to refuse (or to show --help)
        assert stop.code == 0 and ("--help" in argv or "--version" in argv), \
            f"{page}: `{line}` is refused: {capsys.readouterr().err.strip()}"


# run for real: no bus, no emulator, seconds each (paths as the pages give them, from the repository root)
RUN = ["motioncard cases", "motioncard backends", "motioncard layout", "motioncard sweep --example robustness",
       "motioncard eds --machine dyna1007-io --module",
       "motioncard plan examples/gcode/pocket.ngc --machine dyna1007-xyz --tools examples/gcode/tools.tbl"]


@pytest.mark.slow
@pytest.mark.parametrize("line", RUN)
def test_the_examples_that_need_nothing_else_run(line, cli):
    assert any(shown.startswith(line) for _, shown in EXAMPLES + MENTIONS), f"`{line}` is no longer an example in the pages"
    done = cli(*_argv(line), cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip(), f"`{line}` printed nothing"
