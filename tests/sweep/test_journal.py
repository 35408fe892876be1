"""The journal keeps every whole line, drops a torn one, and refuses another sweep's folder."""

from __future__ import annotations

import json

import pytest

from famsim.sweep.journal import JOURNAL_NAME, Journal, JournalError


def test_rows_survive_a_reopen_and_a_torn_last_line_is_dropped(tmp_path):  # noqa: ANN001
    with Journal.open(tmp_path, "abc", {"gains": {}}) as journal:
        for run_id in range(3):
            journal.append({"run_id": run_id, "value": run_id * 0.1})
    path = tmp_path / JOURNAL_NAME
    whole = path.read_bytes()
    path.write_bytes(whole + b'{"run_id": 3, "val')  # a line cut short by a power cut
    with Journal.open(tmp_path, "abc", {"gains": {}}) as journal:
        assert sorted(journal.rows) == [0, 1, 2]
        assert journal.rows[1]["value"] == 0.1
        journal.append({"run_id": 3, "value": 0.3})
    lines = path.read_text().splitlines()
    assert len(lines) == 5  # header + 4 runs, the torn bytes gone
    assert json.loads(lines[-1]) == {"run_id": 3, "value": 0.3}


def test_floats_come_back_exactly(tmp_path):  # noqa: ANN001
    values = [0.1 + 0.2, 1e-300, 123456.789e-12, float("nan")]
    with Journal.open(tmp_path, "abc", {}) as journal:
        journal.append({"run_id": 0, "values": values})
    with Journal.open(tmp_path, "abc", {}) as journal:
        back = journal.rows[0]["values"]
    assert back[:3] == values[:3] and back[3] != back[3]


def test_another_sweeps_folder_is_refused_unless_restarted(tmp_path):  # noqa: ANN001
    with Journal.open(tmp_path, "abc", {}) as journal:
        journal.append({"run_id": 0})
    with pytest.raises(JournalError, match=r"holds runs of another sweep.*--restart"):
        Journal.open(tmp_path, "xyz", {})
    with pytest.raises(JournalError, match="another sweep"):
        Journal.header_of(tmp_path, "xyz")
    assert Journal.header_of(tmp_path, "abc")["digest"] == "abc"
    with Journal.open(tmp_path, "xyz", {}, restart=True) as journal:
        assert journal.rows == {}
    assert Journal.header_of(tmp_path, "xyz")["digest"] == "xyz"


def test_a_file_that_is_not_a_journal_is_refused(tmp_path):  # noqa: ANN001
    (tmp_path / JOURNAL_NAME).write_text('{"something": "else"}\n')
    with pytest.raises(JournalError, match="not a famsim sweep journal"):
        Journal.open(tmp_path, "abc", {})


def test_a_second_sweep_on_the_same_folder_is_refused_while_the_first_runs(tmp_path):  # noqa: ANN001
    with Journal.open(tmp_path, "abc", {}) as journal:
        journal.append({"run_id": 0})
        with pytest.raises(JournalError, match="another famsim sweep is running on this folder"):
            Journal.open(tmp_path, "abc", {})
    with Journal.open(tmp_path, "abc", {}) as journal:  # released when the first closed
        assert sorted(journal.rows) == [0]
