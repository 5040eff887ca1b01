"""What every ``hetskills`` command module shares: the consoles, one-line errors, the library option."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console

console = Console()
err_console = Console(stderr=True)

LibraryOption = typer.Option(None, "--library", help="library folder (default: $HETSKILLS_LIBRARY or .cache/library)")


def fail(message: str, code: int = 2) -> None:
    """One line on stderr, no traceback."""
    err_console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def library_dir(library: Optional[Path]) -> Path:
    from ..motion.build import default_library_dir

    return library or default_library_dir()
