"""The documentation's generated reference lists every command and every setting.

``scripts/gen_reference.py`` renders the page ``mkdocs build`` adds to the site as
``reference.md``; here it is rendered in-process and checked against the typer application
and ``Settings`` themselves: every leaf command has its section, every option of it is in
that section, and every setting has its ``DUALGUIDE_*`` row with a description.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest
import typer

from app.cli import cli
from app.core.config import Settings

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def gen():  # noqa: ANN201 (a module)
    spec = importlib.util.spec_from_file_location(
        "gen_reference", ROOT / "scripts" / "gen_reference.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _leaves(command, path: list[str]):  # noqa: ANN001, ANN202
    subs = getattr(command, "commands", None)
    if subs is None:
        yield " ".join(path), command
        return
    for name, sub in subs.items():
        if not getattr(sub, "hidden", False):
            yield from _leaves(sub, [*path, name])


def _sections(page: str) -> dict[str, str]:
    parts = re.split(r"^### `([^`]+)`$", page, flags=re.M)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def test_every_command_and_option_is_in_the_reference(gen) -> None:  # noqa: ANN001
    sections = _sections(gen.render())
    leaves = dict(_leaves(typer.main.get_command(cli), ["dualguide"]))
    assert {"dualguide serve", "dualguide study create", "dualguide export"} <= set(leaves)
    assert set(sections) == set(leaves)
    for name, command in leaves.items():
        for param in command.params:
            if getattr(param, "hidden", False):
                continue
            shown = param.name.upper() if param.param_type_name == "argument" else param.opts[0]
            assert f"`{shown}`" in sections[name], (name, shown)


def test_every_setting_is_in_the_reference_with_a_description(gen) -> None:  # noqa: ANN001
    page = gen.render()
    rows = {
        m.group(1): m.group(2)
        for m in re.finditer(r"^\| `DUALGUIDE_([A-Z0-9_]+)` \|.*\| ([^|]*) \|$", page, re.M)
    }
    assert set(rows) == {name.upper() for name in Settings.model_fields}
    undescribed = sorted(name for name, text in rows.items() if not text.strip())
    assert not undescribed, f"settings without a description in Settings' docstring: {undescribed}"


def test_a_setting_described_in_the_docstring_gets_that_text(gen) -> None:  # noqa: ANN001
    described = gen.setting_descriptions()
    assert described["public_url"].startswith("the address participants and experimenters")
    # "a / b: text" entries describe both fields
    assert described["head_max_bytes"] == described["head_max_count"]
