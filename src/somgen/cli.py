"""The ``somgen`` command line: a thin click layer over the library functions of the same names.

Each command parses options, calls one library function and prints a short result. Bad input ends
with one line ``somgen: error: <file>: <what>; <what to do>`` and exit status 1 (2 for usage errors),
without a traceback unless ``--debug``.
"""
from __future__ import annotations

import logging
import sys

import click

from . import __version__
from .errors import SomgenError

log = logging.getLogger("somgen")


class Context:
    """Options shared by every command."""

    def __init__(self, debug: bool = False, quiet: bool = False) -> None:
        self.debug = debug
        self.quiet = quiet

    @property
    def progress(self) -> bool:
        return not self.quiet


pass_ctx = click.make_pass_decorator(Context, ensure=True)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="somgen")
@click.option("--debug", is_flag=True, help="Show full tracebacks on errors.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bars or informational output.")
@click.pass_context
def cli(ctx: click.Context, debug: bool, quiet: bool) -> None:
    """somgen: Semantic Occupancy Maps and the Spot the Difference benchmark for any indoor 3D scene."""
    ctx.obj = Context(debug=debug, quiet=quiet)
    logging.basicConfig(level=logging.WARNING if quiet else logging.INFO, format="somgen: %(message)s", stream=sys.stderr)


def echo(ctx: Context, message: str) -> None:
    """Informational output on stdout unless ``--quiet``."""
    if not ctx.quiet:
        click.echo(message)


@cli.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@pass_ctx
def info(ctx: Context, file: str, as_json: bool) -> None:
    """Summarise a SOM or variant file: grid, classes with object counts and areas, occupancy."""
    import json

    from .som.summary import summarise_som, format_summary

    summary = summarise_som(file)
    click.echo(json.dumps(summary, indent=1) if as_json else format_summary(summary))


@cli.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--out", "-o", required=True, type=click.Path(dir_okay=False), help="PNG to write.")
@click.option("--no-crop", is_flag=True, help="Draw the whole grid, not just the explorable area.")
@click.option("--navigable", is_flag=True, help="Shade the navigable floor.")
@click.option("--trajectory", type=click.Path(dir_okay=False), help="An agent trajectory .npz to draw over the map.")
@pass_ctx
def render(ctx: Context, file: str, out: str, no_crop: bool, navigable: bool, trajectory: str | None) -> None:
    """Render a SOM or variant (with its diff) to a PNG; optionally an agent trajectory over it."""
    if trajectory:
        from .render.trajectory import render_trajectory

        render_trajectory(file, trajectory, out)
    else:
        from .render.som import render_som

        render_som(file, out, crop=not no_crop, show_navigable=navigable)
    echo(ctx, f"wrote {out}")


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the CLI, turning :class:`SomgenError` into one line and exit status 1."""
    debug = "--debug" in (argv if argv is not None else sys.argv[1:])
    try:
        cli.main(args=argv, prog_name="somgen", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("somgen: aborted", err=True)
        sys.exit(130)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except SomgenError as exc:
        if debug:
            raise
        click.echo(f"somgen: error: {exc.line()}", err=True)
        sys.exit(1)
    sys.exit(0)


if __name__ == "__main__":
    main()
