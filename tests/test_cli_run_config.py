"""`coordbench run --config FILE`: a run file's fields, overridden by the flags given."""

import json

from coordbench.cli import main


def test_run_file_fields_with_flags_over_them(tmp_path, data_dir, capsys):
    config = tmp_path / "probe.yaml"
    config.write_text("# a probe\ncontroller: rbc\ndistrict: vermont3\nseed: 0\nbudget: smoke\n"
                      "options: {gain: 0.5}\n")
    out = tmp_path / "run"
    assert main(["run", "--config", str(config), "--seed", "2", "--option", "deadband=0.2", "--out", str(out),
                 "--data-dir", str(data_dir)]) == 0
    run = json.loads((out / "config.json").read_text())["run"]
    assert run == {"controller": "rbc", "district": "vermont3", "seed": 2, "budget": "smoke",
                   "reference": "constant_mean", "options": {"gain": 0.5, "deadband": 0.2}, "backend": "fast"}
    # The same run again from its own record's fields is the same run folder (reused, not refused).
    again = tmp_path / "again.yaml"
    again.write_text(json.dumps(run))
    assert main(["run", "--config", str(again), "--out", str(out), "--data-dir", str(data_dir)]) == 0
    capsys.readouterr()


def test_run_refusals_name_what_is_wrong(tmp_path, capsys):
    assert main(["run", "--out", str(tmp_path / "x")]) == 2
    assert "run needs --controller NAME or --config FILE" in capsys.readouterr().err
    assert main(["run", "--controller", "rbc", "--option", "gain=high", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--option gain=high: the value is not JSON" in err and err.count("\n") == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller: rbc\nseeds: 3\n")
    assert main(["run", "--config", str(bad), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "unknown key 'seeds'" in err
    assert not (tmp_path / "x").exists()
