"""scripts/tensegrity_context_probe.py --summary: variants are kept apart (VPG / ES, step size,
episodes, multipliers) and each step's share comes with its t interval (synthetic rows; the
experts' speeds are the committed table's)."""
import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import tensegrity_context_probe as probe  # noqa: E402


def es_row(seed, alpha, after):
    return {"t0": 0.6, "incline": 0.0, "seed": seed, "alpha": alpha, "dt": 0.1, "trajs": 8,
            "es_sigma": 0.15, "speed_0": 0.0, "speed_line": {"1.0": after}}


def test_summary_keeps_variants_apart_and_gives_intervals(tmp_path):
    expert = json.loads((probe.R / "table.json").read_text())["rows"][0]
    assert expert["incline_deg"] == 0.0
    e = expert["expert"]["speed_bar_lengths_s"]
    rows = [es_row(0, 1e-3, 0.5 * e), es_row(1000, 1e-3, 0.7 * e),
            es_row(0, 2e-3, 0.9 * e), es_row(1000, 2e-3, 0.9 * e),
            {"t0": 0.6, "incline": 0.0, "seed": 0, "alpha": 0.5, "dt": 0.1,
             "speed_0": 0.0, "speed_full_step": 0.1 * e, "speed_line": {"1.0": 0.2 * e}}]
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"rows": rows}))
    out = probe.summarise([str(path)]).splitlines()
    es1 = [x for x in out if "alpha 0.001," in x]
    assert len(es1) == 1 and "0.500 / 0.700" in es1[0] and "0.600 [" in es1[0]
    es2 = [x for x in out if "alpha 0.002," in x]
    assert len(es2) == 1 and "0.900 [0.900, 0.900]" in es2[0]
    vpg = [x for x in out if x.startswith("| VPG")]
    assert len(vpg) == 2 and "0.100" in vpg[0] and "0.200" in vpg[1]
    assert "0: 0.000 -> " in es1[0]


def test_the_summary_needs_no_line_rows(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"rows": [{"t": 0.5, "incline": 0.0, "speed": 0.25}]}))
    assert probe.summarise([str(path)]).splitlines()[2] == "| 0.5 | 0.250 |"
    with pytest.raises(SystemExit):
        probe.main([])


def test_checkpoint_rows_sort_beside_line_rows(tmp_path):
    e = json.loads((probe.R / "table.json").read_text())["rows"][0]["expert"][
        "speed_bar_lengths_s"]
    ck = dict(es_row(0, 1e-3, 0.4 * e), t0="m", checkpoint="meta/m.safetensors")
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"rows": [es_row(0, 1e-3, 0.5 * e), ck]}))
    out = probe.summarise([str(path)])
    assert "evaluate_policy from m | m |" in out and "| 0.6 | ES step x1.0 |" in out


def test_checkpoint_needs_es(capsys):
    with pytest.raises(SystemExit) as exc:
        probe.main(["--checkpoint", "x.safetensors", "--out", "o.json"])
    assert exc.value.code == 2 and "--checkpoint needs --es" in capsys.readouterr().err
