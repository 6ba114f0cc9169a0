"""``maglab plants``: the preset registry."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from maglab.cli.common import dump_json
from maglab.plants import presets

__all__ = ["register"]


def register(app: typer.Typer, console) -> None:
    @app.command("plants")
    def plants_command(
        as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
    ) -> None:
        """List the plant presets."""
        rows = [{"name": p.name, "description": p.description, "seed": p.seed} for p in presets()]
        if as_json:
            print(dump_json({"presets": rows}))
            return
        t = Table(title="plant presets", title_justify="left")
        for c in ("name", "description", "seed"):
            t.add_column(c)
        for r in rows:
            t.add_row(r["name"], r["description"], r["seed"])
        console.print(t)
