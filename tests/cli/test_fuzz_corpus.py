"""Every broken file in tests/data/fuzz/ through the command that reads it.

Each must be answered with exit 2 and one ``error:`` line that names the file, with no
traceback, before any work runs; a file named ``ok_*`` is one a command promises to
read (a recording cut before its first chunk) and must exit 0 with no error. The
corpus is written by tests/data/fuzz/make_corpus.py; a file added there is replayed
here by its suffix, with no change to this test.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tactilekit.cli import main

CORPUS = Path(__file__).resolve().parents[1] / "data" / "fuzz"
SUFFIXES = (".ply", ".npz", ".obj", ".mcap", ".jsonl", ".json")
FILES = sorted(p for p in CORPUS.iterdir() if p.suffix in SUFFIXES)


def argv_for(path: Path, tmp: Path) -> list[str]:
    """The command a user would give this kind of file to."""
    return {
        ".ply": ["complete", str(path), "--out", str(tmp / "o.ply"), "-c", "primitive"],
        ".npz": ["complete", str(path), "--out", str(tmp / "o.ply"), "-c", "primitive"],
        ".obj": ["objects", "show", str(path), "--out", str(tmp / "o.png")],
        ".mcap": ["record", "show", str(path)],
        ".jsonl": ["report", str(path), "--out", str(tmp / "report")],
        ".json": ["benchmark", "--config", str(path), "--results", str(tmp / "r.jsonl")],
    }[path.suffix]


def test_the_corpus_covers_every_reader():
    kinds = {p.suffix for p in FILES}
    assert kinds == set(SUFFIXES)
    assert len(BAD) >= 60 and READABLE


BAD = [p for p in FILES if not p.name.startswith("ok_")]
READABLE = [p for p in FILES if p.name.startswith("ok_")]


@pytest.mark.parametrize("path", READABLE, ids=[p.name for p in READABLE])
def test_damaged_file_a_command_promises_to_read(path, tmp_path, capsys):
    assert main(argv_for(path, tmp_path)) == 0
    captured = capsys.readouterr()
    assert "error" not in captured.err and "cut off" in captured.out


@pytest.mark.parametrize("path", BAD, ids=[p.name for p in BAD])
def test_broken_file_is_one_error_line_exit_2(path, tmp_path, capsys):
    code = main(argv_for(path, tmp_path))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert path.name in lines[0], "the message names the file"
    assert "Traceback" not in err
    # found before any work: nothing was written
    assert not any(tmp_path.iterdir()), list(tmp_path.iterdir())
