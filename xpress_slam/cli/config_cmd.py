"""``xpress-slam dump-config``: the effective configuration as YAML, each field's description as a comment."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..config import config_to_yaml, load_config
from .app import app, console


@app.command("dump-config")
def dump_config(
    config: Optional[Path] = typer.Option(None, "--config", "-c", help="YAML file overriding the defaults."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Write to this file instead of the terminal."),
) -> None:
    """Print the full configuration (defaults, overridden by --config), each field with its description.

    Example: xpress-slam dump-config > my.yaml, then keep only the fields you change.
    """
    text = config_to_yaml(load_config(config))
    if out is None:
        console.print(text, markup=False, highlight=False, end="", soft_wrap=True)
    else:
        if out.exists():
            from ..errors import XpressSlamError

            raise XpressSlamError(f"{out}: exists; refusing to overwrite")
        out.write_text(text)
        console.print(f"wrote {out}")
