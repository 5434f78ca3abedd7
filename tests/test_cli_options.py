"""Bad option values: every command refuses them before any work, with exit 2 and
one line ``baliza COMMAND: error: --OPTION: ...`` (never a traceback, never exit 1)."""

from __future__ import annotations

import time

import pytest

from baliza.main import main

RUN = ["--d", "65", "--p", "900"]

CASES = [
    # (argv, option named in the message)
    (["check", "paper", "--timeout", "nan"], "--timeout"),
    (["check", "paper", "--timeout", "inf"], "--timeout"),
    (["check", "paper", "--timeout", "-1"], "--timeout"),
    (["check", "paper", "--depth", "0"], "--depth"),
    (["check", "paper", "--induction", "1000"], "--induction"),
    (["check", "paper", "--rlimit", "-5"], "--rlimit"),
    (["check", "paper", "-o", "no-such-dir/report.txt"], "--output"),
    (["verify", "paper", "--search-budget", "-1"], "--search-budget"),
    (["verify", "paper", "--search-seed", "-1"], "--search-seed"),
    (["sim", "paper", *RUN, "--t-max", "1e308"], "--t-max"),
    (["sim", "paper", *RUN, "--dt", "1e-7"], "simulator steps"),
    (["sim", "paper", *RUN, "--dt", "nan"], "--dt"),
    (["sim", "paper", "--d", "-5", "--p", "900"], "--d"),
    (["sim", "paper", "--d", "65", "--p", "inf"], "--p"),
    (["sim", "paper", *RUN, "--plot", "x.txt"], "--plot"),
    (["sim", "paper", *RUN, "--sensors-plot", "no-such-dir/s.png"], "--sensors-plot"),
    (["sim", "paper", *RUN, "--seed", "-1"], "--seed"),
    (["manual", "no-such.csv", *RUN, "--t-max", "0"], "--t-max"),
    (["search", "paper", "--time", "nan"], "--time"),
    (["search", "paper", "--budget", "0"], "--budget"),
    (["search", "paper", "--dt", "1e-9"], "simulator steps"),
    (["search", "paper", "--plot", "cex.bmp"], "--plot"),
    (["search", "paper", "--shrink-budget", "-1"], "--shrink-budget"),
    (["sweep", "paper", "--out", "no-such-dir/x.csv"], "--out"),
    (["sweep", "paper", "--out", "x.txt"], "--out"),
    (["sweep", "paper", "--plot", "x.txt"], "--plot"),
    (["sweep", "paper", "--d", "1:2:100000", "--p", "1:2:100000"], "at most 10,000,000"),
    (["sweep", "paper", "--seeds", "1000000000"], "--seeds"),
    (["sweep", "paper", "--chunk", "0"], "--chunk"),
    (["sweep", "paper", "--chunk", "-3"], "--chunk"),
    (["sweep", "paper", "--workers", "0"], "--workers"),
    (["sweep", "paper", "--t-max", "inf"], "--t-max"),
    (["sweep", "paper", "--d", "a:b:c"], "--d"),
]


@pytest.mark.parametrize(("argv", "option"), CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_option_exit_2_before_any_work(argv: list[str], option: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    t0 = time.perf_counter()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"baliza {argv[0]}: error: "), err
    assert option in err, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    # refused before any work: no table analysis, no simulation (generous bound)
    assert time.perf_counter() - t0 < 5.0


def test_unreachable_dask_scheduler_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    # a closed port on this machine: refused at once
    argv = ["sweep", "paper", "--backend", "dask", "--scheduler", "tcp://127.0.0.1:9",
            "--connect-timeout", "3", "--d", "50:60:2", "--p", "800:900:2"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("baliza sweep: error: cannot reach the Dask scheduler"), err
    assert len(err.strip().splitlines()) == 1, err
