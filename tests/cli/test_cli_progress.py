"""Progress a person sees: a few plain lines with counts and an ETA off a terminal, rich bars on one; the
commands report through it (here `rigor synth`)."""
import io

import pytest
from rich.console import Console

from rigor.cli import main
from rigor.cli.progress import StageProgress, eta_s, progress
from rigor.pipeline.prepare import set_progress_hook


def test_eta_is_the_mean_rate_so_far():
    assert eta_s(10.0, 2, 10) == pytest.approx(40.0)
    assert eta_s(3.0, 0, 10) is None and eta_s(3.0, 5, 5) == 0


def test_plain_lines_are_few_and_carry_counts_and_eta():
    out = io.StringIO()
    show = StageProgress(out, terminal=False)
    for i in range(41):
        show("predict", i, 40)
    lines = out.getvalue().splitlines()
    assert 3 <= len(lines) <= 6
    assert lines[-1].split()[:2] == ["predict", "40/40"] and "ETA" not in lines[-1]
    assert all("ETA" in ln for ln in lines[:-1])


def test_terminal_bars_show_every_stage_with_counts():
    buf = io.StringIO()
    con = Console(file=buf, force_terminal=True, width=100)
    with StageProgress(io.StringIO(), terminal=True, bars_console=con) as show:
        for stage, n in (("render", 3), ("verify", 2)):
            for i in range(n + 1):
                show(stage, i, n)
    text = buf.getvalue()
    assert "render" in text and "3/3" in text and "verify" in text and "2/2" in text


def test_the_display_is_the_pipelines_hook_while_open_and_only_then():
    with progress(stream=io.StringIO()) as show:
        assert set_progress_hook(show) is show  # (re-setting returns the one installed by progress())
    assert set_progress_hook(None) is None


def test_synth_reports_its_panoramas(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "c"), "--panoramas", "3", "--size", "64x32"]) == 0
    err = capsys.readouterr().err
    assert "panoramas" in err and "3/3" in err and "gt cloud" in err
