"""`rigor synth`: bad arguments are one-line errors with exit code 2; a good call writes a capture and prints
one summary line."""
from __future__ import annotations

from rigor.cli import main


def test_cli_bad_arguments_exit_2_one_line(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "a"), "--size", "300x100"]) == 2
    assert main(["synth", "--out", str(tmp_path / "b"), "--world", "floorplan",
                 "--floorplan", str(tmp_path / "missing.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("rigor: error:") for line in err)
    assert "2:1" in err[0] and "missing.png" in err[1]


def test_cli_writes_capture_and_summary(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["synth", "--out", str(out), "--panoramas", "3", "--size", "64x32"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.count("\n") == 0 and "3 panoramas 64x32" in line
    assert (out / "capture.json").is_file() and (out / "gt/cloud.ply").is_file()
