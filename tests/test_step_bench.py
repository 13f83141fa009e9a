"""bench.step_bench: the side-by-side step benchmark runs and reports every row (no timing asserted)."""

import numpy as np
import pytest

from bench import step_bench


def test_a_short_run_reports_every_row_with_its_accuracy():
    res = step_bench.run_case("small", steps=6, replay=2, craft=2)
    assert res["status"] == "ok" and res["n_steps"] == 6 and res["formation_err_max_m"] < 0.05
    rows = res["rows"]
    assert set(rows) == {"ours: controller step (rti_daqp)", "ours: solve (rti_daqp)",
                         "floor: our QP back end on the same QPs", "DAQP alone on the same QPs (its clocks)",
                         "CasADi sqpmethod+qrqp per craft (SX)", "do-mpc make_step per craft"}
    assert len(rows["ours: controller step (rti_daqp)"]["per_step"]) == 5          # the first plan is untimed
    assert rows["floor: our QP back end on the same QPs"]["note"] == (
        "2 steps, 0 QPs not solved; 0 of 8 QPs went to DAQP (the equality step failed its gate)")
    assert rows["DAQP alone on the same QPs (its clocks)"]["note"] == "2 steps, 0 QPs not solved"
    for name in ("floor: our QP back end on the same QPs", "DAQP alone on the same QPs (its clocks)"):
        floor = rows[name]["per_step"]      # wall of our back end; DAQP's own clocks
        assert len(floor) == 2 and all(0 < t < 0.1 for t in floor)
    assert "measured on 2 of 4 craft and scaled" in rows["CasADi sqpmethod+qrqp per craft (SX)"]["note"]
    text = step_bench.table(res)
    assert "max formation error" in text and "| floor: our QP back end on the same QPs |" in text
    qp = res["qp"]["rows"]      # the floor's alternatives, measured on the same QPs
    assert set(qp) == {"daqp.solve from Python (cold)", "  its own clocks (setup + solve)", "daqp.Model update(A) + solve",
                       "daqp.solve on 2 threads", "condensed: the states eliminated (NumPy, batched)",
                       "  + daqp.solve on the condensed QP (14 variables)"}
    assert all(len(r["per_qp"]) >= 2 for r in qp.values())
    assert "| daqp.Model update(A) + solve |" in step_bench.qp_table(res["qp"])


def test_the_replayed_qps_are_each_steps_own():
    """The compiled linearisation writes every call into one buffer: each replayed step keeps its own QP."""
    su, _, calls, _ = step_bench.closed_loop("small", 4)
    rti = step_bench._rti(su)
    qps = list(step_bench._qps(rti, calls, 3))
    for (p, x0), qp in zip(calls[1:4], qps):
        fresh = rti.qp_at(x0.reshape(rti.n, rti.nz), p.reshape(rti.n, rti.np_))
        np.testing.assert_array_equal(qp[0], fresh[0])
        np.testing.assert_array_equal(qp[1], fresh[1])
    assert not np.array_equal(qps[0][1], qps[2][1])


@pytest.mark.parametrize("argv, why", [(["--cases", "huge"], "unknown case 'huge'"),
                                       (["--steps", "0"], "--steps 0 must be >= 1")])
def test_bad_arguments_are_one_line_errors(argv, why, capsys):
    assert step_bench.main(argv) == 2
    assert why in capsys.readouterr().err
