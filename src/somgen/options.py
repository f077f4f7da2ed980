"""Options every somgen command shares, defined once (in the style of rasterio's ``rio/options.py``).

``--jobs`` (an int >= 1), ``--overwrite``, ``--keep-going``, and ``--quiet``/``--debug``, which
:func:`add_common_options` adds to every subcommand so that they work after it too
(``somgen build-som ... -q``) as well as before it.
"""
from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any, TypeVar

import click

F = TypeVar("F", bound=Callable[..., Any])  # a command function a decorator returns as it is


def jobs_option(help: str = "Worker processes.") -> Callable[[F], F]:
    """``--jobs/-j N``: worker processes, validated >= 1."""
    return click.option("--jobs", "-j", type=click.IntRange(1, 1024), default=1, show_default=True, help=help)


def overwrite_option(help: str = "Rebuild outputs made from other inputs or settings (else refused; matching ones are kept).",
                     ) -> Callable[[F], F]:
    """``--overwrite``: rebuild instead of refusing an output whose fingerprint differs."""
    return click.option("--overwrite", is_flag=True, help=help)


data_root_option = click.option(
    "--data-root", "project_root", type=click.Path(file_okay=False), default=None,
    help="Project data root with soms/, episodes/, predictions/, evaluation/ [default: $SOMGEN_DATA_ROOT, "
         "data_root in ./somgen.toml, else ./somgen-data].")

shard_option = click.option(
    "--shard", default=None, metavar="I/N", help="Only every N-th episode starting at I (0 <= I < N), for job arrays.")

def keep_going(help: str = "Go on past failed scenes/floors/episodes; list the failures at the end (one line each) "
                            "and exit with status 1."):
    """``--keep-going``: run the other tasks of a batch when some fail, then report them and fail."""
    return click.option("--keep-going", is_flag=True, help=help)


keep_going_option = keep_going()


def _set_quiet(ctx: click.Context, _param, value: bool) -> bool:
    if value:
        from .cli import Context

        ctx.ensure_object(Context).quiet = True
        logging.getLogger().setLevel(logging.WARNING)
    return value


def _set_debug(ctx: click.Context, _param, value: bool) -> bool:
    if value:
        from .cli import Context

        ctx.ensure_object(Context).debug = True
    return value


def common_options() -> list[click.Option]:
    """Fresh ``--quiet/-q`` and ``--debug`` options for one subcommand."""
    return [click.Option(["--quiet", "-q"], is_flag=True, expose_value=False, is_eager=True, callback=_set_quiet,
                         help="No progress bars or informational output."),
            click.Option(["--debug"], is_flag=True, expose_value=False, is_eager=True, callback=_set_debug,
                         help="Show full tracebacks on errors.")]


def add_common_options(group: click.Group) -> None:
    """Give every subcommand of ``group``, and of its groups (``splits show``), the common options (those it
    does not define itself)."""
    for command in group.commands.values():
        if isinstance(command, click.Group):
            add_common_options(command)
            continue
        names = {opt for p in command.params for opt in getattr(p, "opts", [])}
        command.params.extend(o for o in common_options() if not names & set(o.opts))
