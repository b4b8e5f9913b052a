"""The findings of the paper, checked on the paper's own published numbers and on altered ones."""

from svae_lab.report.findings import FINDINGS, check_findings, findings_markdown, paper_table1


def test_every_finding_holds_on_the_papers_own_numbers():
    table, confusions = paper_table1()
    rows = check_findings(table, confusions)
    assert len(rows) == len(FINDINGS)
    assert all(row.paper and row.ours for row in rows), [r.claim for r in rows if not r.ours]
    text = findings_markdown(rows)
    assert "9 of 9 findings hold" in text
    assert "svae 82.0, next vae_mlp 78.9" in text  # best average, with the runner-up
    assert "81.1 % to row collision, 2.2 % correct" in text  # PCA+MLR's untraversable column


def test_a_finding_that_fails_is_marked_with_both_numbers():
    table, confusions = paper_table1()
    table = {method: values.copy() for method, values in table.items()}
    table["vae_mlp"][4] = 85.0  # two-stage now beats joint training on average
    table["mlp"][0] = 95.0  # and MLP's normal accuracy drops below 96 %
    rows = {row.claim: row for row in check_findings(table, confusions)}
    joint = rows["joint beats two-stage training (svae > vae_mlp, average)"]
    assert not joint.ours and joint.paper
    assert joint.ours_text == "svae 82.0 vs vae_mlp 85.0"
    assert not rows["SVAE has the best average accuracy"].ours
    normal = rows["normal ≥ 96 % for every method"]
    assert not normal.ours and normal.ours_text == "lowest mlp 95.0"
    assert "✗ svae 82.0 vs vae_mlp 85.0" in findings_markdown(list(rows.values()))


def test_claims_on_methods_not_trained_are_left_out():
    table, _ = paper_table1()
    only = {method: table[method] for method in ("svae", "vae_mlp")}
    rows = check_findings(only, {})
    claims = {row.claim for row in rows}
    assert "joint beats two-stage training (svae > vae_mlp, average)" in claims
    assert not any("PCA+MLR" in claim or "MLP has" in claim for claim in claims)
