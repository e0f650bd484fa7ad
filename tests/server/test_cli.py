"""The jaql command line's help (server/cli.py)."""

from __future__ import annotations

import pytest

from server.cli import build_parser


def bench_help(name: str, capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as stopped:
        build_parser().parse_args(["bench", name, "--help"])
    assert stopped.value.code == 0
    return " ".join(capsys.readouterr().out.split())  # argparse wraps lines


def test_bench_help_gives_each_default_once(capsys: pytest.CaptureFixture[str]) -> None:
    text = bench_help("mountain-car", capsys)
    assert "phase-two training runs (default 500)" in text
    assert "independent experiments (default 10)" in text
    assert "exploration probability (default 0.3)" in text
    assert "(default 0)" in text  # --evaluation-workers: zero is a default worth showing


def test_bench_help_keeps_a_default_its_help_already_states(
    capsys: pytest.CaptureFixture[str],
) -> None:
    text = bench_help("mountain-car-optimal", capsys)
    assert "grid points per state variable (default 301)" in text
    assert text.count("(default 301)") == 1


def test_switches_and_paths_show_no_default(capsys: pytest.CaptureFixture[str]) -> None:
    text = bench_help("ablation", capsys)
    assert "(6.1 counts it as IVH)" in text  # --hull-only, off unless given
    assert "(default None)" not in text and "(default False)" not in text
