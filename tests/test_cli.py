"""The ``ballmill`` dispatcher: help, version, and one-line user errors."""

import subprocess
import sys

import ballmill


def test_help_lists_demo_and_exits_zero(capsys):
    assert ballmill.main([]) == 0
    out = capsys.readouterr().out
    assert "demo" in out and "SI" in out


def test_version_flag():
    proc = subprocess.run(
        [sys.executable, "-m", "ballmill", "--version"], capture_output=True, text=True
    )
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"ballmill {ballmill.__version__}"


def test_user_error_is_one_line_with_exit_2(monkeypatch, capsys):
    def failing(args):
        raise ValueError("--fps = 0: must be > 0 frames per second")

    parser = ballmill.build_parser()
    args = parser.parse_args(["demo"])
    monkeypatch.setattr(ballmill, "build_parser", lambda: _Fixed(parser, args, failing))
    assert ballmill.main(["demo"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("ballmill demo: error: --fps = 0")


class _Fixed:
    """A parser stand-in that returns prepared arguments with a given handler."""

    def __init__(self, parser, args, func):
        self.parser, self.args = parser, args
        self.args.func = func

    def parse_args(self, argv):
        return self.args

    def print_help(self):
        self.parser.print_help()
