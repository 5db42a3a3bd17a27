"""The comparison's tables and sentences are computed from the metrics: hand-made documents, closed-form
expected counts and percentages."""

from __future__ import annotations

from aeromanip.reporting import comparison


def _m(x, psi, q, ee, status="COMPLETE", step=0.3, violations=0, p99=None):
    iae = {"x": x, "y": 0.1, "z": 0.1, "phi": 0.01, "theta": 0.02, "psi": psi}
    iae |= {f"q{i + 1}": v for i, v in enumerate(q)}
    return {
        "status": status,
        "iae": iae,
        "end_effector": {"iae": ee},
        "timing": {"control_step_ms": {"median": step, "p99": 2 * step if p99 is None else p99}},
        "constraint_violations": {"joint_rate": violations, "joint_rate_max_excess": 0.5},
    }


METRICS = {
    "s": {
        "lpv-mpc": _m(1.0, 0.1, [1.0, 1.0], 2.0, step=0.3),
        "ertf": _m(2.0, 0.05, [2.0, 0.5], 3.0, step=0.2, violations=4),
        "lpv-mpc-notube": _m(1.0, 0.1, [1.0, 1.005], 2.0),
        "nmpc": _m(0.5, 0.1, [1.0, 1.0], 1.0, status="DIVERGED"),
    }
}


def test_comparison_sentences_count_and_name_the_task_metrics():
    """lpv-mpc vs ertf: lower on x, q1, end effector (3 of 7: x, y, z, ψ, q1, q2, ee), higher on ψ and q2;
    task costs 1+0.1+0.1+0.1+1+1 = 3.3 and 2+0.1+0.1+0.05+2+0.5 = 4.75. A run that did not complete is
    said so, not compared."""
    lines = comparison.comparison_sentences(METRICS, ["s"], ["lpv-mpc", "ertf", "nmpc"])
    assert lines[0] == (
        "On s, `lpv-mpc` is lower than `ertf` on 3 of the 7 task metrics (x, q1, end effector) and higher "
        "on 2 (ψ, q2); task cost 3.3 against 4.75."
    )
    assert lines[1] == "On s, `nmpc` did not complete (DIVERGED); `lpv-mpc` did."


def test_ablation_below_one_percent_does_not_change_the_result():
    """notube's task cost 3.305 against 3.3: +0.15 %, under the 1 % threshold."""
    (line,) = comparison.ablation_sentences(METRICS, ["s"], ["lpv-mpc-notube"])
    assert "does not change the result on s (+0.2 %)" in line
    table = comparison.ablation_table(METRICS, ["s"], ["lpv-mpc-notube"])
    assert "3.3 (+0.2 % vs `lpv-mpc`)" in table  # 3.305 to 3 significant digits


def test_winner_sentences_per_category():
    (line,) = comparison.winner_sentences(METRICS, ["s"], ["lpv-mpc", "ertf", "nmpc"])
    assert "tracking: `lpv-mpc` (task cost 3.3)" in line
    assert "constraints: `lpv-mpc` (0 violating samples)" in line
    assert "compute: `ertf` (0.2 ms median, 0.4 ms p99 per control step)" in line


def test_winner_sentence_names_both_compute_leaders_when_median_and_p99_differ():
    # ertf has the lower median (0.2 against 0.3 ms), lpv-mpc the lower p99 (0.35 against 0.5 ms).
    m = {"s": METRICS["s"] | {"ertf": _m(2.0, 0.05, [2.0, 0.5], 3.0, step=0.2, p99=0.5)}}
    m["s"]["lpv-mpc"] = _m(1.0, 0.1, [1.0, 1.0], 2.0, step=0.3, p99=0.35)
    (line,) = comparison.winner_sentences(m, ["s"], ["lpv-mpc", "ertf"])
    assert "compute: `ertf` by median (0.2 ms per control step), `lpv-mpc` by p99 (0.35 ms)." in line


def test_certificate_cell_is_null_when_mostly_clamped():
    m = {"s": {"a": {"tube": {"arm_containment": None, "arm_imposed": 13, "arm_clamped": 1587}}}}
    assert "null (clamped at 1587 steps)" in comparison.certificate_table(m, ["s"], ["a"])


def test_authority_table_states_the_share_of_the_rotors_authority():
    lim = {
        "f_z": [[0.0], [150.0]],
        "tau": [[-9.95, -11.49, -0.69], [9.95, 11.49, 0.69]],
        "tau_arm": [[-5.0] * 3, [5.0] * 3],
        "tau_authority": [[-17.3, -20.0, -1.2], [17.3, 20.0, 1.2]],
    }
    table = comparison.authority_table({"lpv-mpc": lim})
    assert "9.95 of 17.3 (58 %)" in table and "0.69 of 1.2 (58 %)" in table and "0 – 150" in table
    thrusts = comparison.authority_table(
        {"nmpc": lim | {"inputs": "rotor thrusts", "rotor_thrust": [[0.0], [25.0]]}}
    )
    assert "up to 17.3 (rotor thrusts 0–25 N)" in thrusts
