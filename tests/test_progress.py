"""Logging and progress: stage timings, the bar on stderr, and clean JSON on stdout."""

from __future__ import annotations

import json
import logging

import pytest

from qapcorr.cli import main
from qapcorr.progress import Stages, progress_default


def test_stages_time_log_and_draw_on_stderr(capsys, caplog):
    caplog.set_level(logging.INFO, logger="qapcorr")
    st = Stages("job", total=3, progress=True)
    with st.stage("load"):
        pass
    for _ in range(2):
        with st.stage("iqp", append=True, label="IQP"):
            pass
    timings = st.close()
    assert set(timings) == {"load", "iqp", "total"} and len(timings["iqp"]) == 2
    assert all(t >= 0 for t in [timings["load"], *timings["iqp"]])
    out = capsys.readouterr()
    assert out.out == "" and "job" in out.err  # the bar is drawn on stderr only
    assert any("job: IQP" in r.getMessage() for r in caplog.records)


def test_no_bar_when_not_on_a_terminal(capsys):
    # under pytest stdout is captured, not a terminal: the automatic choice is no bar
    assert progress_default() is False
    st = Stages("quiet")
    with st.stage("x"):
        pass
    st.close()
    assert capsys.readouterr().err == ""


@pytest.mark.slow
def test_json_output_is_one_object_and_verbose_logs_go_to_stderr(capsys):
    assert main(["-v", "demo", "--json", "--n-x", "6", "--n-y", "12", "--n-coarse", "150",
                 "--time-limit", "20"]) == 0
    out = capsys.readouterr()
    d = json.loads(out.out)  # nothing but the JSON object on stdout
    assert d["alignments"][0]["kind"] == "primary"
    assert "match: total" in out.err and "\r" not in out.err  # stage logs, no bar
