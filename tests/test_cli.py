"""The ``nwn`` command: help lists the commands, each command works and fails clearly."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from nwnlib.cli import main

LOG = "r1(7):p9(y4),p6(y3)-r2(6):p9(y4),p8(y8)\nr1(9):p6(y3),p3(y1)\n\nr3(5):p9(y4),p6(y3)\n\n"


def test_console_script_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "nwnlib.cli", "--help"], capture_output=True,
                         text=True, check=True).stdout
    assert "usage: nwn" in out
    for command in ("env", "log", "cases", "generate", "replay"):
        assert f"    {command} " in out


def test_env_text_and_json(capsys):
    assert main(["env", "shopping_mall"]) == 0
    text = capsys.readouterr().out
    assert "10 places, 30 directed moves, 4 robots" in text
    assert "p9 {y4} cap 5: p6 5s, p8 6s, p10 6s" in text
    assert main(["env", "shopping_mall", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["places"]["p3"] == ["y1"]
    assert len(data["moves"]) == 30 and ["p9", "p6", 5.0] in data["moves"]


def test_env_bad_file_names_key(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nplaces: {p1: [y1], p2: [y2]}\nmoves: [[p1, p11, 3]]\n"
                   "capacity: {default: 1}\nteam: {robots: 1, start: p1}\n")
    assert main(["env", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nwn: error: ") and str(bad) in err and "moves[0][1]" in err and "'p11'" in err


def test_env_missing_file(capsys):
    assert main(["env", "no_such_env"]) == 2
    assert "no_such_env" in capsys.readouterr().err


def test_log_summary_and_frame(tmp_path, capsys):
    log = tmp_path / "log.txt"
    log.write_text(LOG)
    frame = tmp_path / "frame.csv"
    assert main(["log", str(log), "--frame", str(frame)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary | {"path": None} == {"path": None, "trajectories": 2, "steps": 3, "actions": 4,
                                        "robots": [1, 2, 3], "mean_steps": 1.5, "max_steps": 2}
    lines = frame.read_text().splitlines()
    assert lines[0] == "trajectory,step,action,robot,duration,p_start,p_end,y_start,y_end"
    assert lines[1:] == ["0,0,0,1,7.0,9,6,y4,y3", "0,0,1,2,6.0,9,8,y4,y8",
                         "0,1,0,1,9.0,6,3,y3,y1", "1,0,0,3,5.0,9,6,y4,y3"]


def test_log_malformed_names_line_and_column(tmp_path, capsys):
    log = tmp_path / "log.txt"
    log.write_text("r1(7):p9(y4),p6(y3)\nr2(5)p9(y4),p8(y8)\n")
    assert main(["log", str(log)]) == 2
    # line 2, column 6: "r2(5)" is 5 characters, the missing ':' would be the 6th.
    assert f"{log}:2:6: expected ':' after the duration" in capsys.readouterr().err


def test_unknown_command_is_usage_error():
    with pytest.raises(SystemExit) as exc:
        main(["frobnicate"])
    assert exc.value.code == 2
