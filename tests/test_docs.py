from qsmc.scenario import DOC_BEGIN, DOC_END

from .conftest import generated


def test_scenario_key_table_is_current(root):
    text = (root / "docs" / "scenarios.md").read_text(encoding="utf-8")
    table = text.split(DOC_BEGIN, 1)[1].split(DOC_END, 1)[0].strip()
    fresh = generated("from qsmc.scenario import reference_table; sys.stdout.write(reference_table())")
    assert table == fresh.strip(), "run: python -m qsmc.scenario --update-docs"


def test_controller_table_is_current(root):
    from qsmc.controllers import registry

    text = (root / "docs" / "controllers.md").read_text(encoding="utf-8")
    table = text.split(registry.DOC_BEGIN, 1)[1].split(registry.DOC_END, 1)[0].strip()
    fresh = generated("from qsmc.controllers import registry; sys.stdout.write(registry.markdown_table())")
    assert table == fresh.strip(), "run: python -m qsmc.controllers.registry --update-docs"
