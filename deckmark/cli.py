"""The ``deckmark`` command line: one group, a sub-command per area.

Each area keeps its own commands in ``<area>/cli.py`` as a click command or group named
``cli``. They are imported only when that sub-command runs, so ``deckmark --help`` stays
fast and the spine keeps no import of any area.
"""

from __future__ import annotations

import importlib
import sys

import click

from . import __version__
from .errors import DeckmarkError

# sub-command -> (module holding `cli`, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "families": ("deckmark.families.cli", "AprilTag code families: list, show, generate, export, theory."),
    "markers": ("deckmark.markers.cli", "Printable tags, recursive arrays, ArUco grids and ChArUco boards."),
    "render": ("deckmark.render.cli", "Physically based frames of a marker on a deck, with ground truth."),
    "detect": ("deckmark.bench.detect.cli", "Run a detector on images and estimate tag and array poses."),
    "armcost": ("deckmark.bench.armcost.cli", "Emulated JeVois A33 (Cortex-A7) cost of a detector configuration."),
    "bench": ("deckmark.bench.cli", "Render, detect and score a scenario; write tidy results."),
    "sequence": ("deckmark.bench.sequence.cli", "Landing approaches as image sequences: trajectory, IMU, the thesis's UKF."),
    "falsepos": ("deckmark.bench.fpharness.cli", "False positives per candidate quad on images with no marker."),
    "report": ("deckmark.reports.cli", "HTML reports: layout selection, parameter sweep, lens sizing, thesis."),
    "export": ("deckmark.bench.export.cli", "A render folder or bench run as a COCO keypoints or BOP data set."),
}


class LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(SUBCOMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in SUBCOMMANDS:
            return None
        module_name, short_help = SUBCOMMANDS[name]
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                return click.Command(name, short_help=f"(not available yet) {short_help}",
                                     callback=lambda: _fail(f"'deckmark {name}' is not built yet"))
            raise
        command = module.cli
        command.name = name
        command.short_help = short_help
        return command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        # Help lists the one-line summaries without importing every area.
        with formatter.section("Commands"):
            formatter.write_dl([(name, short) for name, (_, short) in SUBCOMMANDS.items()])


def refuse_renamed(renamed: dict[str, str]):
    """A click decorator: hidden options for the flags in ``renamed`` (old -> new) that stop the
    command with one line naming the new flag, so an old script fails clearly, not silently."""
    def refuse(ctx: click.Context, param: click.Parameter, value) -> None:
        if value not in (None, ()):
            old = param.opts[0]
            raise DeckmarkError(f"{old} was renamed {renamed[old]} (the name the setting has in scenarios, "
                                f"results and Python); expected {renamed[old]}", source="command line", field=old)

    def decorate(command):
        for k, old in enumerate(renamed):
            # a name of its own: "--threads" would otherwise share the parameter "threads" of the
            # option that replaced it
            command = click.option(old, f"_renamed_flag_{k}", expose_value=False, hidden=True, multiple=True,
                                   callback=refuse)(command)
        return command
    return decorate


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _os_error(exc: OSError) -> str:
    from .store import describe_os_error

    return describe_os_error(exc, exc.filename or "a file")


def _fail(message: str) -> None:
    raise click.ClickException(message)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="deckmark")
def cli() -> None:
    """deckmark: choose a marker, detector settings and camera for landing on a moving deck.

    Units: lengths take a unit (m, cm, mm, in); angles are in degrees on the command line.
    """


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the main thread is, so that the writes under way clean up as on Ctrl-C."""


def _terminate(signum, frame) -> None:
    raise _Terminated()


def main(argv: list[str] | None = None) -> int:
    """Entry point: bad input is printed as one line, never as a traceback."""
    import signal
    import threading

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _main(argv)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv: list[str] | None) -> int:
    try:
        cli.main(args=argv, prog_name="deckmark", standalone_mode=False)
    except DeckmarkError as exc:
        click.echo(f"error: {exc}", err=True)
        return 2
    except click.exceptions.Abort as exc:
        # click turns Ctrl-C into Abort; SIGTERM arrives the same way
        terminated = isinstance(exc.__context__, _Terminated)
        click.echo(f"{'terminated' if terminated else 'interrupted'}; rerun the same command to resume", err=True)
        return 143 if terminated else 130
    except click.UsageError as exc:
        # one line like every other bad input (click's own form is three, usage and hint included)
        command = exc.ctx.command_path if exc.ctx is not None else "deckmark"
        click.echo(f"error: {command}: {_one_line(exc.format_message())}", err=True)
        return 2
    except click.ClickException as exc:
        click.echo(f"error: {_one_line(exc.format_message())}", err=True)
        return 2
    except OSError as exc:
        # an environment fault no step turned into words: a full disk, a vanished file
        click.echo(f"error: {_os_error(exc)}", err=True)
        return 2
    except RecursionError:
        from .limits import MAX_DOCUMENT_DEPTH

        click.echo(f"error: an input is nested too deep to read; expected at most {MAX_DOCUMENT_DEPTH} "
                   "levels of lists and mappings", err=True)
        return 2
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, _Terminated)
        click.echo(f"{'terminated' if terminated else 'interrupted'}; rerun the same command to resume", err=True)
        return 143 if terminated else 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
