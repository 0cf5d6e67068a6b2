from qsmc.scenario import DOC_BEGIN, DOC_END, reference_table


def test_scenario_key_table_is_current(root):
    text = (root / "docs" / "scenarios.md").read_text(encoding="utf-8")
    table = text.split(DOC_BEGIN, 1)[1].split(DOC_END, 1)[0].strip()
    assert table == reference_table().strip(), "run: python -m qsmc.scenario --update-docs"


def test_controller_table_is_current(root):
    from qsmc.controllers import registry

    text = (root / "docs" / "controllers.md").read_text(encoding="utf-8")
    table = text.split(registry.DOC_BEGIN, 1)[1].split(registry.DOC_END, 1)[0].strip()
    assert table == registry.markdown_table().strip(), "run: python -m qsmc.controllers.registry --update-docs"
