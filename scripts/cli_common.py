#!/usr/bin/python3
"""cli_common.py: the command-line conventions every Python script of scripts/ shares.

Not a command: the scripts import it (`import cli_common`; they run from scripts/, which Python
puts first on sys.path). Bad input gets exactly one line on stderr, `NAME: error: WHAT` (NAME the
script's file name), and exit status 2, before the script makes anything:
  Parser                   argparse.ArgumentParser whose errors are that one line (argparse's own
                           are a usage block and a second line)
  positive_int, count      argparse types: a whole number >= 1, >= 0
  fail(msg)                print the line and exit 2
  run(main)                call main() and turn an unreadable or malformed input file (OSError,
                           bad JSON, CSV, YAML or UTF-8) into the line instead of a traceback
Usage: /usr/bin/python3 scripts/cli_common.py --help   (prints this text)
"""

import argparse
import os
import sys


def prog_name():
    """The running script's file name, e.g. `sweep_table.py`."""
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "script"


def fail(message, prog=None):
    """Print `PROG: error: MESSAGE` (one line) on stderr and exit 2."""
    line = " ".join(str(message).split())  # one line, whatever the message held
    sys.stderr.write("%s: error: %s\n" % (prog or prog_name(), line))
    sys.exit(2)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, `PROG: error: MESSAGE (see PROG --help)`."""

    def error(self, message):
        name = self.prog.split()[0]  # a sub-command's parser is "NAME SUB"
        fail("%s (see %s --help)" % (message, name), name)


def _whole(text, least):
    try:
        value = int(text, 10)
    except ValueError:
        value = None
    if value is None or value < least:
        raise argparse.ArgumentTypeError("must be a whole number at least %d, got '%s'" %
                                         (least, text))
    return value


def positive_int(text):
    """argparse type: a whole number >= 1."""
    return _whole(text, 1)


def count(text):
    """argparse type: a whole number >= 0."""
    return _whole(text, 0)


def run(main, *args):
    """sys.exit(main(*args)), with a malformed or unreadable input file as one line, exit 2."""
    import csv
    import json
    bad = [OSError, json.JSONDecodeError, UnicodeDecodeError, csv.Error]
    yaml = sys.modules.get("yaml")
    if yaml is not None:
        bad.append(yaml.YAMLError)
    try:
        code = main(*args)
    except tuple(bad) as e:
        if isinstance(e, OSError) and e.filename is not None:
            fail("cannot use '%s': %s" % (e.filename, e.strerror or e))
        if isinstance(e, json.JSONDecodeError):
            fail("an input file is not valid JSON: %s" % e)
        fail("%s: %s" % (type(e).__name__, e))
    except KeyboardInterrupt:
        sys.exit(130)
    sys.exit(code)


if __name__ == "__main__":
    if sys.argv[1:2] in (["-h"], ["--help"]):
        print(__doc__.strip())
        sys.exit(0)
    fail("this is a module the scripts import, not a command (see cli_common.py --help)")
