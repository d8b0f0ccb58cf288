"""What the command-line front ends share: bad input is one error line and exit status 2."""

from __future__ import annotations

import argparse


class UsageError(Exception):
    """A bad flag or input: reported as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of argparse's usage block
        raise UsageError(message)
