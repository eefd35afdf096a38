"""Writes docs/reference.md: every ``dualguide`` command and every ``DUALGUIDE_*`` setting.

The page is generated from the code, so it cannot drift from it: the commands, their
arguments and options (with help and defaults) from the typer application
(``app.cli.cli``), the settings (environment variable, type, default, description) from
``app.core.config.Settings``, whose docstring describes each field.

    .venv/bin/python scripts/gen_reference.py                 # print the page
    .venv/bin/python scripts/gen_reference.py --out FILE.md   # write it to a file

The page is not kept in the repository: ``mkdocs build`` adds it to the site as
``reference.md`` at every build (``scripts/mkdocs_hooks.py``), so the site always shows the
code it was built from. ``tests/test_docs.py`` checks that it lists every command and
every setting, each with a description.
"""

from __future__ import annotations

import argparse
import inspect
import re
import sys
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
ENV_PREFIX = "DUALGUIDE_"

HEADER = """# Reference

Every command of `dualguide` and every server setting. This page is generated from the
code by `scripts/gen_reference.py` at every `mkdocs build`.
`dualguide COMMAND --help` prints the same for one command.
"""


def commands() -> Iterator[tuple[str, Any]]:
    """(full name, click command) of every leaf command of ``dualguide``, in name order."""
    import typer

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from app.cli import cli

    def walk(command: Any, path: list[str]) -> Iterator[tuple[str, Any]]:
        subs = getattr(command, "commands", None)
        if subs is None:
            yield " ".join(path), command
            return
        for name in sorted(subs):
            if not getattr(subs[name], "hidden", False):
                yield from walk(subs[name], [*path, name])

    yield from walk(typer.main.get_command(cli), ["dualguide"])


def _cell(text: str) -> str:
    """``text`` on one line, safe inside a Markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _default(param: Any) -> str:
    if getattr(param, "is_flag", False):
        return "off" if not param.default else "on"
    default = param.default
    if param.required or default is None or callable(default):
        return ""
    if isinstance(default, (list, tuple)):
        return ", ".join(map(str, default))
    return f"`{default}`"


def _param_name(param: Any) -> str:
    if param.param_type_name == "argument":
        return f"`{param.name.upper()}`"
    names = [*param.opts, *param.secondary_opts]
    return " / ".join(f"`{name}`" for name in names)


def command_section(name: str, command: Any) -> list[str]:
    """The Markdown of one command: its help and a table of its arguments and options."""
    lines = [f"### `{name}`", ""]
    help_text = inspect.cleandoc(command.help or "")
    if help_text:
        lines += [help_text.split("\n\n")[0].replace("\n", " "), ""]
    params = [p for p in command.params if not getattr(p, "hidden", False)]
    if params:
        lines += ["| argument / option | default | what it does |", "| --- | --- | --- |"]
        for param in params:
            required = " (required)" if param.required else ""
            help_cell = _cell(getattr(param, "help", None) or "") + required
            lines.append(f"| {_param_name(param)} | {_default(param)} | {help_cell} |")
        lines.append("")
    return lines


def setting_descriptions() -> dict[str, str]:
    """Each field's description, from ``Settings``' docstring (``name: text`` entries;
    ``a / b: text`` describes both)."""
    from app.core.config import Settings

    doc = inspect.cleandoc(Settings.__doc__ or "")
    out: dict[str, str] = {}
    names: list[str] = []
    for line in doc.splitlines():
        entry = re.match(r"^([a-z_]+(?: / [a-z_]+)*): (.*)$", line)
        if entry:
            names = entry.group(1).split(" / ")
            for field in names:
                out[field] = entry.group(2)
        elif line.startswith("    ") and names:
            for field in names:
                out[field] += " " + line.strip()
        else:
            names = []
    return out


def _type(annotation: Any) -> str:
    if typing.get_origin(annotation) is typing.Literal:
        return " or ".join(f"`{value}`" for value in typing.get_args(annotation))
    args = typing.get_args(annotation)
    if args:
        return " or ".join(_type(a) for a in args)
    if annotation is type(None):
        return "unset"
    return getattr(annotation, "__name__", str(annotation))


def _setting_default(field: Any) -> str:
    default = field.default
    if default is None:
        return "unset"
    if isinstance(default, bool):
        return "`1`" if default else "`0`"
    if default == "":
        return "empty"
    return f"`{default}`"


def settings_section() -> list[str]:
    """The Markdown table of every ``Settings`` field."""
    from app.core.config import Settings

    described = setting_descriptions()
    lines = [
        "## Settings",
        "",
        f"Each setting is an environment variable `{ENV_PREFIX}<NAME>` (or a line in a `.env`",
        "file in the directory the server starts in); `dualguide serve` options override",
        "some of them. They live in `app/core/config.py`.",
        "",
        "| variable | type | default | what it does |",
        "| --- | --- | --- | --- |",
    ]
    for name, field in Settings.model_fields.items():
        env = f"`{ENV_PREFIX}{name.upper()}`"
        text = _cell(described.get(name, ""))
        lines.append(f"| {env} | {_type(field.annotation)} | {_setting_default(field)} | {text} |")
    return [*lines, ""]


def render() -> str:
    """The whole reference page."""
    lines = [HEADER, "## Commands", ""]
    lines += ["| command | what it does |", "| --- | --- |"]
    found = list(commands())
    for name, command in found:
        anchor = re.sub(r"[^a-z0-9 -]", "", name.lower()).replace(" ", "-")
        short = _cell(inspect.cleandoc(command.help or "").split("\n\n")[0])
        lines.append(f"| [`{name}`](#{anchor}) | {short} |")
    lines.append("")
    for name, command in found:
        lines += command_section(name, command)
    lines += settings_section()
    return "\n".join(lines).rstrip() + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, help="write the page to this file")
    args = parser.parse_args()
    text = render()
    if args.out:
        args.out.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
