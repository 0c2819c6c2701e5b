"""Errors reach the user as one plain ``error:`` line with the promised exit code."""

from __future__ import annotations

import pytest

from tactilekit.cli import main
from tactilekit.cli.common import UI, print_error


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["explore", "--seed", "abc"], "'--seed'"),
        (["explore", "--no-such-option"], "--no-such-option"),
        (["benchmark", "-j", "-1"], "'--workers'"),
        (["no-such-command"], "no-such-command"),
    ],
)
def test_usage_error_is_one_error_line_exit_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and needle in lines[0]
    assert "--help" in lines[0]


def test_no_arguments_show_help_exit_2(capsys):
    assert main([]) == 2
    captured = capsys.readouterr()
    assert "Usage" in captured.out + captured.err


@pytest.mark.parametrize("text", ["a[/]b.ply", "[/bold]", "got [nan nan nan]", "[red]x[/red]"])
def test_messages_are_plain_text_not_markup(text, capsys):
    print_error(f"bad {text}")
    assert capsys.readouterr().err.strip() == f"error: bad {text}"
    UI().log(f"note {text}")
    assert capsys.readouterr().err.strip() == f"note {text}"


def test_missing_file_with_brackets_is_named_exit_2(tmp_path, capsys):
    missing = tmp_path / "a[/]b.ply"
    assert main(["complete", str(missing), "--out", str(tmp_path / "o.ply")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "a[/]b.ply" in err


def test_record_show_path_with_brackets(tmp_path, capsys):
    from tactilekit.record.writer import Recorder

    path = tmp_path / "[b]x[/b].mcap"
    with Recorder(path):
        pass
    assert main(["record", "show", str(path)]) == 0
    assert "[b]x[/b].mcap" in capsys.readouterr().out


def test_help_into_a_closed_pipe_is_no_traceback():
    import subprocess
    import sys

    res = subprocess.run(
        f"{sys.executable} -m tactilekit touch --help | head -1",
        shell=True,
        capture_output=True,
        text=True,
    )
    assert "Traceback" not in res.stderr, res.stderr
