"""What every ``vt-*`` command shares at the command line: one-line usage errors, exit status 2.

A command's ``main(argv)`` parses with ``Parser`` and raises on bad input (``ValueError``, a missing
file, ...), as library code does; its console script is ``command(main)``, which turns such an error
into one line on stderr (``vt-sim: scenario 'nosuch': no such file, ...``) and exit status 2, argparse's
convention for usage errors, with the traceback only under ``--debug``. Counts, seeds and lengths are
checked by the argument types below while parsing, before anything is written.
"""

import argparse
import functools
import sys
from pathlib import Path

from vt_drake.recording.reader import LogError

# What bad input raises: a wrong value or name, a missing or foreign file, an output that exists.
USAGE_ERRORS = (ValueError, FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError, LogError)
SEED_LIMIT = 2**31  # seeds are Drake RandomGenerator and NumPy seeds: 0 <= seed < 2^31


class Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (``prog: error: message``) instead of the usage text."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(kind, test, what):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not test(value):
            raise argparse.ArgumentTypeError(f"{text} is not {what}")
        return value

    parse.__name__ = what  # argparse names the type in its messages
    return parse


count_arg = _number(int, lambda v: v >= 1, "a whole number >= 1")
natural_arg = _number(int, lambda v: v >= 0, "a whole number >= 0")
seed_arg = _number(int, lambda v: 0 <= v < SEED_LIMIT, f"a seed (a whole number, 0 <= seed < {SEED_LIMIT})")
positive_arg = _number(float, lambda v: v > 0, "a number > 0")
non_negative_arg = _number(float, lambda v: v >= 0, "a number >= 0")
share_arg = _number(float, lambda v: 0 <= v <= 1, "a share between 0 and 1")


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """``--config FILE`` (a run config in YAML or JSON, e.g. a run folder's ``config.json``: its settings over
    the preset's and the other options') and ``--set KEY=VALUE`` (repeatable; a dotted key of the config dataclass, e.g.
    ``policy.episodes=0``, the value in YAML): every setting of a run, with no flag declared for it."""
    parser.add_argument("--config", help="a run config file (YAML or JSON): its settings over the preset's")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a setting (dotted key; YAML value)"
    )


def _merged(base: dict, over: dict) -> dict:
    """``over`` on ``base``, nested configs merged key by key (a dict-valued setting is replaced whole when
    ``base`` holds it as anything but a config)."""
    out = dict(base)
    for key, value in over.items():
        nested = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = _merged(out[key], value) if nested else value
    return out


def resolve_config(schema, base, args):
    """The run config: ``base`` (the preset with the command's own options), then ``--config``'s file (a
    run folder's derived keys, such as its representation's digest, dropped), then ``--set``'s settings,
    read back as ``schema`` by the typed loader (``vt_drake.run_config.load_config``): an unknown key or a
    wrong type is a usage error."""
    import yaml

    from vt_drake.run_config import DERIVED, load_config, plain

    data = plain(base)
    if args.config:
        given = yaml.safe_load(Path(args.config).read_text()) or {}
        if not isinstance(given, dict):
            raise ValueError(f"--config {args.config}: not a mapping of settings")
        data = _merged(data, {k: v for k, v in given.items() if k not in DERIVED})
    for item in args.set:
        key, equals, value = item.partition("=")
        if not equals or not key:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        *path, last = key.split(".")
        over = {last: yaml.safe_load(value)}
        for part in reversed(path):
            over = {part: over}
        data = _merged(data, over)
    try:
        return load_config(schema, data)
    except RuntimeError as error:  # Drake's typed loader: an unknown key, a wrong type
        raise ValueError(f"run config: {error}") from None


def command(main, name: str | None = None):
    """The console script of ``main``: bad input is one line on stderr and exit status 2 (the traceback
    too with ``--debug``); Ctrl-C exits 130 without a traceback."""

    @functools.wraps(main)
    def run(argv=None):
        argv = list(sys.argv[1:] if argv is None else argv)
        debug = "--debug" in argv
        if debug:
            argv.remove("--debug")
        prog = name or f"vt-{main.__module__.rsplit('.', 1)[-1]}"
        try:
            return main(argv)
        except USAGE_ERRORS as error:
            if debug:
                raise
            message = str(error) if not isinstance(error, FileNotFoundError) or not error.filename else None
            message = message or f"{error.filename}: no such file"
            print(f"{prog}: error: {message}", file=sys.stderr)
            raise SystemExit(2) from None
        except SystemExit as stop:
            if isinstance(stop.code, str):  # a command's own one-line refusal
                text = stop.code if stop.code.startswith(prog) else f"{prog}: error: {stop.code}"
                print(text, file=sys.stderr)
                raise SystemExit(2) from None
            raise
        except KeyboardInterrupt:
            if debug:
                raise
            print(f"{prog}: interrupted", file=sys.stderr)
            raise SystemExit(130) from None

    return run
