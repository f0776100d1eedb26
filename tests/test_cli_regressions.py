"""New-user defects found by reading and running the CLI (issue 12's list): each a clean
one-line error with exit status 2, never a traceback or a silent success."""

from __future__ import annotations

import pytest

from monoexplore.cli import main


def test_replay_of_a_file_that_is_not_a_recording_fails(tmp_path, capsys) -> None:
    for text, why in (("not an MCAP file\n", "is not an MCAP file"),
                      ("hello\n", "holds no recorded messages")):
        junk = tmp_path / "notes.mcap"
        junk.write_text(text)
        assert main(["replay", str(junk)]) == 2
        err = capsys.readouterr().err
        assert why in err and str(junk) in err and "Traceback" not in err


@pytest.mark.parametrize("seconds", ["-5", "0", "nan", "inf", "abc"])
def test_record_refuses_a_duration_that_is_not_positive(tmp_path, capsys, seconds) -> None:
    out = tmp_path / "ds"
    with pytest.raises(SystemExit) as exc:
        main(["record", "--room", "airlab", "--trajectory", "survey", "--seconds", seconds,
              "--out", str(out)])
    assert exc.value.code == 2
    assert "--seconds" in capsys.readouterr().err
    assert not out.exists()  # nothing written half-way
