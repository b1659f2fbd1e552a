"""Run the ``mctp`` command line in-process, for the tests of its commands."""

from __future__ import annotations

from mctp.cli import main


def run(capsys, *argv) -> tuple[int, str, str]:
    """Run ``mctp argv`` in-process; return (exit code, stdout, stderr).

    ``argv`` may hold paths and numbers (made strings here); an argparse exit (bad
    option, ``--help``) is returned as its code like any other.
    """
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err
