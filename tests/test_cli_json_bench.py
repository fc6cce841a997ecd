"""``roloma bench --json``: one JSON object on stdout (the results of the sections that ran),
the same numbers as ``--json FILE`` writes, and a progress line per section on stderr."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from roloma.__main__ import main
from roloma._version import __version__
from roloma.commands import bench

#: What the stand-in section measures: floats, an int, a nested table and a NaN (null in JSON).
RESULT = {"median_us": 12.5, "samples": 3, "table": [[1.0, 2.0], [3.0, 4.0]], "missing": math.nan}


@pytest.fixture
def one_section(monkeypatch):
    """``roloma bench`` with one quick section (the real ones take minutes)."""
    calls = []

    def run(args):
        calls.append(args.repeats)
        return dict(RESULT, repeats=args.repeats)

    section = bench.Section(name="blocks", help="stand-in", run=run, format=lambda r: f"blocks: {r['median_us']} us")
    monkeypatch.setattr(bench, "SECTIONS", (section,))
    return calls


def test_bench_json_on_stdout_matches_the_file(one_section, tmp_path: Path, capsys) -> None:
    assert main(["bench", "--blocks", "--repeats", "7", "--json"]) == 0
    out = capsys.readouterr()
    summary = json.loads(out.out)  # stdout is only the JSON
    assert set(summary) == {"version", "sections", "files"}
    assert summary["version"] == __version__ and summary["files"] == {}
    assert summary["sections"] == {"blocks": {**RESULT, "missing": None, "repeats": 7}}
    assert "bench: section 1 / 1: blocks" in out.err
    assert one_section == [7]
    # --json FILE keeps its meaning: the text on stdout and the same sections in FILE
    file = tmp_path / "bench.json"
    assert main(["bench", "--blocks", "--repeats", "7", "--json", str(file)]) == 0
    out = capsys.readouterr()
    assert "blocks: 12.5 us" in out.out and f"wrote {file}" in out.out
    written = json.loads(file.read_text(), parse_constant=lambda c: None)
    assert written["sections"] == summary["sections"]


def test_bench_quiet_prints_no_progress(one_section, capsys) -> None:
    assert main(["bench", "--blocks", "--json", "--quiet"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["sections"]["blocks"]["samples"] == 3
    assert "section" not in out.err


def test_the_nlp_bench_runs_the_default_beside_ipopt_and_prints_their_ratios() -> None:
    """``roloma bench --nlp``: ours is the default solver (auto), the candidate IPOPT by default;
    each ratio is the candidate's time over the default's, per instance and for the means."""
    from roloma.__main__ import build_parser
    from roloma.benchmarks.nlp import _format_candidate

    assert build_parser().parse_args(["bench", "--nlp"]).candidate == "ipopt"
    run = {"p1_ok": True, "p1_it": 20, "p1_obj": 65.0, "p3_ok": True, "p3_obj": -250.3, "p3_status": "Solve_Succeeded",
           "p3_suf_min": 60.1, "p3_suf_mean": 64.1}
    pairs = [{"ours": {**run, "p1_s": 4.0, "p3_s": 10.0, "p3_it": 80},
              "candidate": {**run, "p1_s": 4.0, "p3_s": 30.0, "p3_it": 120}},
             {"ours": {**run, "p1_s": 6.0, "p3_s": 20.0, "p3_it": 90},
              "candidate": {**run, "p1_s": 5.0, "p3_s": 30.0, "p3_it": 100}}]
    text = "\n".join(_format_candidate({"candidate": "ipopt", "rates": {"50": {"candidate": pairs}}}))
    assert "time ratio = ipopt / default" in text
    assert "| ratio 3.00x" in text and "| ratio 1.50x" in text and "| ratio 0.83x" in text
    assert "50 Hz Problem 3 means: default 15.00 s, ipopt 30.00 s, ratio 2.00x" in text
    assert "50 Hz Problem 1 means: default 5.00 s, ipopt 4.50 s, ratio 0.90x" in text


@pytest.mark.parametrize("candidate, plans", [("ipopt", 1), ("riccati", 2)])
def test_the_candidates_problem1_is_not_solved_again_by_the_solver_that_solved_it(monkeypatch, plan_stand_in,
                                                                                   candidate, plans) -> None:
    """The default plans Problem 1 with IPOPT: the IPOPT candidate's Problem 1 is that plan (one
    solve, Problem 3's), another candidate solves its own (two)."""
    import roloma.planning
    from roloma.benchmarks.nlp import _candidate

    calls = []

    def stand_in(task, robot, options, sym=None, baseline=None):  # noqa: ANN001, ANN202
        calls.append(options.problem)
        return plan_stand_in(options.solver.solver, 2.0)

    monkeypatch.setattr(roloma.planning, "plan", stand_in)
    rec = _candidate(None, None, candidate, 500, None, plan_stand_in("ipopt", 1.0))
    assert calls == ([3] if plans == 1 else [1, 3])
    assert rec["p1_s"] == (1.0 if plans == 1 else 2.0)
