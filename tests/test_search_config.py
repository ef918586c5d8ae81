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
