import dataclasses

import pytest

from vexm_bt.search.config import SearchConfig


def test_json_round_trip(tmp_path):
    config = dataclasses.replace(SearchConfig(), lr=1e-3, channels=(8, 8, 8), starts=("fell",))
    config.save(tmp_path / "c.json")
    again = SearchConfig.load(tmp_path / "c.json")
    assert again == config and isinstance(again.channels, tuple)


def test_every_field_has_a_docstring():
    import inspect

    source = inspect.getsource(SearchConfig)
    for field in dataclasses.fields(SearchConfig):
        after = source.split(f"    {field.name}:", 1)[1].splitlines()[1].strip()
        assert after.startswith('"""'), field.name


def test_bad_fields():
    with pytest.raises(ValueError, match="unknown field"):
        SearchConfig.from_json({"learning_rate": 1.0})
    with pytest.raises(ValueError, match="number"):
        SearchConfig.from_json({"lr": "fast"})
    with pytest.raises(ValueError, match="list"):
        SearchConfig.from_json({"channels": 3})
    assert SearchConfig.from_json({"workers": 3.0}).workers == 3


def test_recall_fields_default_off_and_round_trip():
    from vexm_bt.search.config import SearchConfig

    old = SearchConfig.from_json({"seed": 3})  # a config written before the fields: the old rule
    assert old.recall_pixels == 0.0 and old.env_kwargs()["recall"] is None
    new = SearchConfig.from_json({**old.to_json(), "recall_pixels": 144.0, "recall_slope": 0.75})
    assert new.env_kwargs()["recall"] == (144.0, 0.75)
    assert SearchConfig.from_json(new.to_json()) == new
