"""What every ``vt-*`` command shares at the command line: one-line usage errors, exit status 2.

A command's ``main(argv)`` parses with ``Parser`` and raises on bad input (``ValueError``, a missing
file, ...), as library code does; its console script is ``command(main)``, which turns such an error
into one line on stderr (``vt-sim: scenario 'nosuch': no such file, ...``) and exit status 2, argparse's
convention for usage errors, with the traceback only under ``--debug``. Counts, seeds and lengths are
checked by the argument types below while parsing, before anything is written.
"""

import argparse
import functools
import os
import signal
import sys
import threading
import types
from pathlib import Path

from vt_drake.recording.reader import LogError
from vt_drake.run_config import COUNT, LIMIT_TESTS, NATURAL, NON_NEGATIVE, POSITIVE, SEED

# What bad input raises: a wrong value or name, a missing or foreign file, an output that exists, a folder
# this user may not write.
USAGE_ERRORS = (
    ValueError,
    FileNotFoundError,
    FileExistsError,
    IsADirectoryError,
    NotADirectoryError,
    PermissionError,
    LogError,
)


def output_path(path, flag: str) -> Path:
    """``path`` checked as an output before any work is done: not a folder, and its nearest existing folder
    one this user may write (its missing folders are made when it is written); else the error names the
    flag."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{flag} {path}: is a folder")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise PermissionError(f"{flag} {path}: {folder} is not a folder this user may write")
    return path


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


count_arg = _number(int, LIMIT_TESTS[COUNT], COUNT)
natural_arg = _number(int, LIMIT_TESTS[NATURAL], NATURAL)
seed_arg = _number(int, LIMIT_TESTS[SEED], SEED)
positive_arg = _number(float, LIMIT_TESTS[POSITIVE], POSITIVE)
non_negative_arg = _number(float, LIMIT_TESTS[NON_NEGATIVE], NON_NEGATIVE)
share_arg = _number(float, lambda v: 0 <= v <= 1, "a share between 0 and 1")


FLAG = "setting:"  # the argparse dest prefix of a setting's flag: setting:<dotted key>


def add_config_arguments(parser: argparse.ArgumentParser, schema, skip=()) -> None:
    """A flag for every setting of the run config dataclass ``schema`` but those in ``skip`` (dotted keys):
    ``--max-steps`` for ``max_steps``, a nested config's as ``--policy.max-steps``; its help is the field's
    note in the source, its choices and limits the class's ``LIMITS``. A list flag takes values, a dict flag
    KEY=VALUE items (merged over the preset's dict), a bool flag alone is true, ``none`` is None where the
    setting may be. And ``--config FILE`` (a run config in YAML or JSON, e.g. a run folder's ``config.json``)
    and ``--set KEY=VALUE`` (repeatable; a dotted key, the value in YAML): see ``resolve_config``."""
    _setting_flags(parser.add_argument_group("settings (default: the preset's)"), schema, set(skip), "")
    parser.add_argument("--config", help="a run config file (YAML or JSON): its settings over the preset's")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a setting (dotted key; YAML value)"
    )


def _setting_flags(group, schema, skip: set, prefix: str) -> None:
    import dataclasses
    import typing

    from vt_drake.run_config import field_notes

    kinds, notes, limits = typing.get_type_hints(schema), field_notes(schema), getattr(schema, "LIMITS", {})
    for field in dataclasses.fields(schema):
        key = prefix + field.name
        kind = _unless_none(kinds[field.name])
        if key in skip:
            continue
        if dataclasses.is_dataclass(kind):
            _setting_flags(group, kind, skip, key + ".")
            continue
        limit = limits.get(field.name)
        options = {"dest": FLAG + key, "default": argparse.SUPPRESS, "help": notes.get(field.name) or None}
        origin, args = typing.get_origin(kind), typing.get_args(kind)
        if origin is dict:
            value = _value_type(args[1], limit, kinds[field.name])
            options.update(nargs="+", metavar="KEY=VALUE", type=_item_type(value))
        elif origin in (list, tuple):
            options.update(nargs="+", type=_value_type(args[0], limit, kinds[field.name]))
        elif kind is bool:
            options.update(nargs="?", const=True, type=_value_type(bool, None, kinds[field.name]))
        else:
            options.update(type=_value_type(kind, limit, kinds[field.name]))
        if isinstance(limit, tuple) and origin is not dict:  # a setting that may be None takes "none" too
            options["choices"] = (*limit, None) if type(None) in typing.get_args(kinds[field.name]) else limit
        else:
            options.setdefault("metavar", "BOOL" if kind is bool else field.name.upper())
        group.add_argument("--" + key.replace("_", "-"), **options)


def _unless_none(kind):
    """X for ``X | None``, else ``kind``."""
    import typing

    args = [a for a in typing.get_args(kind) if a is not type(None)]
    return args[0] if typing.get_origin(kind) in (typing.Union, types.UnionType) and len(args) == 1 else kind


def _value_type(kind, limit, declared):
    """The argparse type of one value of a setting: parsed as ``kind`` (YAML for anything but a plain
    scalar; ``none`` where ``declared`` admits None), checked against a numeric ``limit`` of ``LIMITS``."""
    import typing

    import yaml

    may_be_none = type(None) in typing.get_args(declared)
    booleans = {"true": True, "yes": True, "1": True, "false": False, "no": False, "0": False}

    def parse(text: str):
        if may_be_none and text.lower() in ("none", "null"):
            return None
        try:
            if kind is bool:
                value = booleans[text.lower()]
            elif kind in (int, float, str):
                value = kind(text)
            else:
                value = yaml.safe_load(text)
        except (ValueError, KeyError, yaml.YAMLError):
            raise argparse.ArgumentTypeError(f"{text!r} is not {getattr(kind, '__name__', kind)}") from None
        if isinstance(limit, str) and not LIMIT_TESTS[limit](value):
            raise argparse.ArgumentTypeError(f"{text} is not {limit}")
        return value

    parse.__name__ = getattr(kind, "__name__", "value")
    return parse


def _item_type(value):
    def parse(text: str):
        key, equals, rest = text.partition("=")
        if not equals or not key:
            raise argparse.ArgumentTypeError(f"{text!r}: expected KEY=VALUE")
        return key, value(rest)

    parse.__name__ = "KEY=VALUE"
    return parse


def _merged(base: dict, over: dict) -> dict:
    """``over`` on ``base``, nested configs merged key by key (a dict-valued setting is replaced whole when
    ``base`` holds it as anything but a config)."""
    out = dict(base)
    for key, value in over.items():
        nested = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = _merged(out[key], value) if nested else value
    return out


def _nested(key: str, value) -> dict:
    *path, last = key.split(".")
    over = {last: value}
    for part in reversed(path):
        over = {part: over}
    return over


def resolve_config(schema, base, args):
    """The run config: ``base`` (the preset, with the command's own defaults), then ``--config``'s file (a
    run folder's derived keys, such as its representation's digest, dropped), then the settings' flags,
    then ``--set``'s settings, read back as ``schema`` by the typed loader
    (``vt_drake.run_config.load_config``): an unknown key, a wrong type or a value outside its limits is a
    usage error."""
    from vt_drake.run_config import DERIVED, load_config, plain, strict_yaml

    data = plain(base)
    if args.config:
        try:
            given = strict_yaml(Path(args.config).read_text()) or {}
        except ValueError as error:
            raise ValueError(f"--config {args.config}: not an accepted YAML or JSON run config ({error})") from None
        if not isinstance(given, dict):
            raise ValueError(f"--config {args.config}: not a mapping of settings")
        data = _merged(data, {k: v for k, v in given.items() if k not in DERIVED})
    for dest, value in vars(args).items():
        if dest.startswith(FLAG):
            value = dict(value) if isinstance(value, list) and value and isinstance(value[0], tuple) else value
            data = _merged(data, _nested(dest.removeprefix(FLAG), value))
    for item in args.set:
        key, equals, value = item.partition("=")
        if not equals or not key:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        try:
            data = _merged(data, _nested(key, strict_yaml(value)))
        except ValueError as error:
            raise ValueError(f"--set {item!r}: {error}") from None
    try:
        return load_config(schema, data)
    except RuntimeError as error:  # Drake's typed loader: an unknown key, a wrong type
        raise ValueError(f"run config: {error}") from None


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would be: every ``finally`` and log-closing handler runs as for Ctrl-C."""


TERMINATED = []  # the SIGTERMs received: a library between the handler and the command (Ray's wait) may
# re-raise Terminated as a plain KeyboardInterrupt


def _terminate(signum, frame):
    TERMINATED.append(signum)
    raise Terminated(f"signal {signum}")


def command(main, name: str | None = None):
    """The console script of ``main``: bad input is one line on stderr and exit status 2 (the traceback
    too with ``--debug``); Ctrl-C exits 130, SIGTERM 143 and SIGHUP 129 (128 + the signal), without a
    traceback, after what was recording is closed."""

    @functools.wraps(main)
    def run(argv=None):
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGTERM, signal.SIGHUP):  # a kill, a closed terminal: as Ctrl-C
                signal.signal(signum, _terminate)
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
        except KeyboardInterrupt as stop:
            if debug:
                raise
            terminated = isinstance(stop, Terminated) or bool(TERMINATED)
            print(f"{prog}: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
            raise SystemExit(128 + (TERMINATED[-1] if TERMINATED else signal.SIGINT)) from None

    return run
