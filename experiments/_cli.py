"""What the command-line front ends share: bad input is one error line and exit status 2 (`UsageError`,
`Parser`), a writable --out, and KEY=VALUE flags read as parameters."""

from __future__ import annotations

import argparse
import os
import tempfile

from orbital_jax.core.types import FLAG_NAMES
from orbital_jax.worlds.worldfile import parse_param_value


class UsageError(Exception):
    """A bad flag or input: reported as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of argparse's usage block
        raise UsageError(message)


def check_out_dir(out: str, flag: str = "--out") -> None:
    """Check, before any work and without leaving anything behind, that `out` is (or can be made) a
    folder this process can write into: every existing part of the path is a folder, and a probe file can
    be created in the deepest existing one (a permission check alone would pass for root)."""

    path = os.path.abspath(out)
    existing = path
    while not os.path.exists(existing):
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        what = "exists and is not a folder" if existing == path else f"{existing} is not a folder"
        raise UsageError(f"{flag} {out}: {what}")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as error:
        raise UsageError(f"{flag} {out}: cannot write into {existing} ({error.strerror})") from None


def key_value(text: str, flag: str) -> tuple[str, str]:
    if "=" not in text:
        raise UsageError(f"{flag} {text!r}: expected KEY=VALUE")
    key, value = text.split("=", 1)
    return key.strip(), value.strip()


def param_value(key: str, text: str, flag: str):
    """A --param or --sweep value: true/false (or 1/0) for a switch, a number (inf where unlimited) else."""

    words = {"true": True, "false": False, "1": True, "0": False}
    if key in FLAG_NAMES:
        if text.lower() not in words:
            raise UsageError(f"{flag} {key}={text}: expected true or false (or 1, 0)")
        value = words[text.lower()]
    else:
        try:
            value = float(text)
        except ValueError:
            raise UsageError(f"{flag} {key}={text}: not a number") from None
    return parse_param_value(key, value, where=flag)
