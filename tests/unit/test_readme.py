"""The README's generated blocks: the campaign block rewritten in place, the command line naming the block
it rewrote, a README without the block refused."""

from __future__ import annotations

from aeromanip.reporting import readme


def _campaign(tmp_path):
    out = tmp_path / "campaign"
    out.mkdir()
    (out / "summary.md").write_text("| run | cost |\n| --- | ---: |\n| a | 1.5 |\n")
    md = tmp_path / "README.md"
    results = f"{readme.BEGIN}\nresults\n{readme.END}"
    md.write_text(f"# x\n{results}\nmid\n{readme.CAMPAIGN_BEGIN}\nold\n{readme.CAMPAIGN_END}\nend\n")
    return out, md


def test_campaign_block_is_replaced_and_nothing_else(tmp_path):
    """Everything outside the campaign markers is kept byte for byte (the results block included); inside
    them stands the summary and the report's path."""
    out, md = _campaign(tmp_path)
    assert readme.update_campaign_block(out, md) == md
    expected = (
        f"# x\n{readme.BEGIN}\nresults\n{readme.END}\nmid\n{readme.CAMPAIGN_BEGIN}\n"
        "| run | cost |\n| --- | ---: |\n| a | 1.5 |\n\n\n"
        f"Full campaign report: `{out / 'report.md'}` (`make campaign`).\n{readme.CAMPAIGN_END}\nend\n"
    )
    assert md.read_text() == expected
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


def test_the_command_line_names_the_block_it_rewrote(tmp_path, capsys):
    out, md = _campaign(tmp_path)
    assert readme.main([str(out), "--readme", str(md), "--campaign"]) == 0
    assert capsys.readouterr().out == f"rewrote the campaign block of {md}\n"


def test_a_readme_without_the_block_is_exit_code_2_naming_the_markers(tmp_path, capsys):
    out, md = _campaign(tmp_path)
    md.write_text("# no markers\n")
    assert readme.main([str(out), "--readme", str(md), "--campaign"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and readme.CAMPAIGN_BEGIN in err and readme.CAMPAIGN_END in err
    assert md.read_text() == "# no markers\n"
