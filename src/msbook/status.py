"""The reproduction status of every result of the paper: where derived, how checked, verdict.

The book's status page is generated from :data:`ROWS`, and ``tests/test_status.py`` checks
that every row's checks exist (each test function in its file, each notebook assertion in its
chapter) and that every cross-reference points at a label the chapters define, so the page
cannot claim a check that is not there.
"""

from __future__ import annotations

from typing import NamedTuple

VERDICTS = ("confirmed", "confirmed, with a minor erratum", "corrected", "not reproduced")


class Row(NamedTuple):
    """One result of the paper.

    Attributes
    ----------
    item : str
        The result, as the paper numbers it.
    label : str
        The MyST label of the book section that derives or reproduces it.
    checks : tuple of str
        ``tests/FILE.py::test_name`` or ``book/CHAPTER.ipynb::text`` (a notebook code cell
        containing ``text`` and an ``assert`` or a checked output).
    verdict : str
        One of :data:`VERDICTS`.
    note : str
        One line of evidence; may link a section with {ref}`text <label>`.
    """

    item: str
    label: str
    checks: tuple[str, ...]
    verdict: str
    note: str


WS = "book/well_specified.ipynb"
MS = "book/misspecified.ipynb"
CT = "book/control.ipynb"
NL = "book/nonlinear.ipynb"

ROWS: tuple[Row, ...] = (
    Row(
        "Prop. III.1 (MS, well-specified)",
        "prop-iii-1",
        (
            "tests/test_asymptotics.py::test_two_routes_agree",
            "tests/test_montecarlo.py::test_closed_forms_match_monte_carlo_paper_system",
        ),
        "confirmed",
        "two routes agree to 1e-10; Monte Carlo within 2 SE at a = 0.5, 0.75, 0.9",
    ),
    Row(
        "Lemma A.1 (noise term of Prop. III.1)",
        "prop-iii-1",
        ("tests/test_asymptotics.py::test_two_routes_agree",),
        "confirmed, with a minor erratum",
        "typo in the appendix statement, no effect: {ref}`the appendix typos <appendix-typos>`",
    ),
    Row(
        "Prop. III.2 (SS rolled out)",
        "prop-iii-2",
        ("tests/test_asymptotics.py::test_paper_values_for_a_half", f"{WS}::paper_route"),
        "confirmed",
        "paper's formula and the delta method agree; SS 116.546 at a = 0.5, H = 5",
    ),
    Row(
        "Lemma A.2 (variance of the single-step fit)",
        "prop-iii-2",
        ("tests/test_montecarlo.py::test_closed_forms_match_monte_carlo_rich_system",),
        "confirmed, with a minor erratum",
        "typo only: {ref}`the appendix typos <appendix-typos>`",
    ),
    Row(
        "Prop. III.3 (I, single-step model with multi-step loss)",
        "prop-iii-3",
        (
            "tests/test_asymptotics.py::test_two_routes_agree_on_a_rich_system",
            "tests/test_estimators.py::test_intermediate_fits_are_the_minimisers_found_by_scipy",
        ),
        "confirmed",
        "closed form derived here (I 163.635 at a = 0.5, H = 5), matches Monte Carlo",
    ),
    Row(
        "Lemma A.3 (variance of the intermediate fit)",
        "prop-iii-3",
        ("tests/test_asymptotics.py::test_two_routes_agree_on_a_rich_system",),
        "confirmed",
        "sandwich form checked against simulation through Prop. III.3",
    ),
    Row(
        "Prop. III.4 (SS ≤ I ≤ MS)",
        "prop-iii-4",
        ("tests/test_asymptotics.py::test_ordering_ss_le_i_le_ms",),
        "confirmed",
        "holds on random systems (hypothesis) and on the paper's",
    ),
    Row(
        "Lemma A.4 (constrained least squares, Hansen)",
        "prop-iii-4",
        ("tests/test_asymptotics.py::test_ordering_ss_le_i_le_ms",),
        "confirmed, with a minor erratum",
        "typo only: {ref}`the appendix typos <appendix-typos>`",
    ),
    Row(
        "Fig. 1 (well-specified, N E[excess] against N)",
        "fig-1",
        ("tests/test_reproduce.py::test_outputs_written",),
        "confirmed, with a minor erratum",
        "the curves are of the excess loss, not the loss: {ref}`erratum <erratum-fig-1>`",
    ),
    Row(
        "Prop. IV.1 (bias of MS)",
        "prop-iv-1",
        (
            "tests/test_bias.py::test_paper_multi_step_formula_is_right",
            "tests/test_bias.py::test_biases_match_a_long_simulation",
        ),
        "confirmed",
        "the paper's formula equals the direct computation to 1e-10",
    ),
    Row(
        "Prop. IV.2 (bias of SS)",
        "prop-iv-2",
        (
            "tests/test_bias.py::test_paper_single_step_formula_contradicts_horizon_one",
            f"{MS}::paper_ss[a]",
        ),
        "corrected",
        "Σ_x̂ should read Σ_x in the single-step limit: {ref}`erratum <erratum-prop-iv-2>`",
    ),
    Row(
        "Prop. IV.3 (bias of I)",
        "prop-iv-3",
        ("tests/test_bias.py::test_intermediate_is_the_global_minimum_for_scalar_output",),
        "confirmed",
        "global minimum checked against a dense grid for scalar outputs",
    ),
    Row(
        "Prop. IV.4 (MS ≤ I ≤ SS)",
        "prop-iv-4",
        ("tests/test_bias.py::test_ordering_ms_le_i_le_ss",),
        "confirmed",
        "for the limits; at finite N the order is reversed for small N",
    ),
    Row(
        "Lemma B.1 (ρ of the single-step limit ≤ 1)",
        "lemma-b-1",
        ("tests/test_bias.py::test_example_spectral_radius",),
        "corrected",
        "holds for the corrected matrix; the proof needed a fix for d_y > 1",
    ),
    Row(
        "Example (ρ ≈ 0.99)",
        "lemma-b-1",
        ("tests/test_bias.py::test_example_spectral_radius", f"{MS}::rho_direct"),
        "corrected",
        "0.98895 with the corrected matrix; the printed matrix gives 0.969",
    ),
    Row(
        "Fig. 2 (misspecified, E L against N)",
        "fig-2",
        ("tests/test_reproduce.py::test_interrupted_then_resumed_equals_uninterrupted",),
        "confirmed",
        "curves converge to the corrected biases",
    ),
    Row(
        "Fig. 3 (the Example across H)",
        "fig-3",
        ("tests/test_reproduce.py::test_fig3_needs_no_datasets",),
        "confirmed",
        "with the corrected B(SS); the printed formula overstates it",
    ),
    Row(
        "Prop. V.1 (SS against I in closed loop)",
        "prop-v-1",
        (
            "tests/test_control.py::test_true_predictor_mpc_is_lqr_at_long_horizon",
            "tests/test_control.py::test_closed_loop_cost_matches_simulation",
        ),
        "confirmed",
        "N E[J̃ − J*]: SS ≈ 4.3 < I ≈ 32 (MS ≈ 8)",
    ),
    Row(
        "Lemma C.1 (cost expansion behind Prop. V.1)",
        "prop-v-1",
        ("tests/test_control.py::test_mpc_gain_minimises_the_planned_cost",),
        "confirmed",
        "checked through Prop. V.1's Monte Carlo",
    ),
    Row(
        "Fig. 4 (well-specified closed-loop cost)",
        "fig-4",
        ("tests/test_control.py::test_control_curves_shapes_and_seed",),
        "confirmed",
        "costs approach the LQR optimum as N grows",
    ),
    Row(
        "Fig. 5 (misspecified closed-loop ρ)",
        "fig-5",
        ("tests/test_control.py::test_single_step_gain_vanishes_when_cb_is_zero",),
        "confirmed, with a minor erratum",
        "the paper's reading holds at small N, not for SS in the limit: "
        "{ref}`what holds of Fig. 5 <fig-5-reading>`",
    ),
    Row(
        "Fig. 6 (nonlinear, error against H)",
        "fig-6",
        (
            "tests/test_koopman.py::test_fig6_orderings_at_reduced_scale",
            "tests/test_koopman.py::test_variance_reading_breaks_the_misspecified_ordering",
            f"{NL}::claims",
        ),
        "confirmed",
        "both orderings hold (paired z > 3) with σ read as a standard deviation: "
        "{ref}`noise-reading`",
    ),
)


def status_markdown(rows: tuple[Row, ...] = ROWS) -> str:
    """The status table as MyST Markdown (rendered by the book's status page)."""
    lines = [
        "| result | derived in | checked by | verdict | evidence |",
        "| --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        checks = "<br>".join(f"`{check}`" for check in row.checks)
        lines.append(
            f"| {row.item} | {{ref}}`{row.label}` | {checks} | **{row.verdict}** | {row.note} |"
        )
    return "\n".join(lines)
