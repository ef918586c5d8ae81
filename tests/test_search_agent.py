import dataclasses
import json
import pickle

import numpy as np
import pytest
import torch

from vexm_bt.errors import ModelFileError
from vexm_bt.search.agent import SearchAgent
from vexm_bt.search.config import SearchConfig
from vexm_bt.search.model import SearchNet
from vexm_bt.search.train import save_policy

REBUILD = "python -m vexm_bt.search.train --out models/"
SMALL = SearchConfig(hidden=16, channels=(4, 4, 4))


def _observation(seed=0):
    rng = np.random.default_rng(seed)
    target = np.zeros(16, np.float32)
    target[5] = 1
    return {"map": rng.integers(0, 255, (48, 64, 3), dtype=np.uint8), "prev_action": np.zeros(8, np.float32), "target": target}


@pytest.fixture
def saved(tmp_path):
    torch.manual_seed(0)
    return save_policy(SearchNet.from_config(SMALL), SMALL, tmp_path)


def test_load_and_act(saved):
    agent = SearchAgent.load(saved)
    state = agent.initial_state()
    for k in range(3):
        action, state = agent.act(_observation(k), state)
        assert 0 <= action < 8
        assert state[0].shape == (1, 16)
    greedy = SearchAgent.load(saved, greedy=True)
    a1, _ = greedy.act(_observation(), None)
    a2, _ = greedy.act(_observation(), None)
    assert a1 == a2


def test_an_agent_told_which_actions_it_may_take_takes_only_those(saved):
    agent = SearchAgent.load(saved, seed=3)
    taken = {agent.act(_observation(k), None, allowed=(0, 2))[0] for k in range(60)}
    assert taken == {0, 2}  # both drawn, nothing else
    free = {agent.act(_observation(k), None)[0] for k in range(60)}
    assert len(free) > 2
    greedy = SearchAgent.load(saved, greedy=True)
    assert greedy.act(_observation(), None, allowed=(5,))[0] == 5


def test_missing_weights_name_the_file_and_the_rebuild_command(tmp_path):
    with pytest.raises(ModelFileError) as err:
        SearchAgent.load(tmp_path / "nothing.pt")
    assert "nothing.pt" in str(err.value) and REBUILD in str(err.value)


def test_missing_config(saved):
    saved.with_suffix(".json").unlink()
    with pytest.raises(ModelFileError) as err:
        SearchAgent.load(saved)
    assert str(saved.with_suffix(".json")) in str(err.value) and REBUILD in str(err.value)


def test_corrupt_weights(saved):
    saved.write_bytes(b"\x00garbage, not a zip archive at all")
    with pytest.raises(ModelFileError, match="not a readable weights file") as err:
        SearchAgent.load(saved)
    assert str(saved) in str(err.value) and REBUILD in str(err.value)


def test_truncated_weights(saved):
    data = saved.read_bytes()
    saved.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError):
        SearchAgent.load(saved)


def test_pickled_code_is_refused(saved):
    # weights_only=True: a file that needs unpickling arbitrary objects is not loaded
    saved.write_bytes(pickle.dumps({"conv": dataclasses.replace(SMALL)}))
    with pytest.raises(ModelFileError):
        SearchAgent.load(saved)


def test_weights_of_another_network(saved):
    torch.save(SearchNet.from_config(dataclasses.replace(SMALL, hidden=32)).state_dict(), saved)
    with pytest.raises(ModelFileError, match="do not match") as err:
        SearchAgent.load(saved)
    assert REBUILD in str(err.value)


def test_not_a_state_dict(saved):
    torch.save([torch.zeros(2)], saved)
    with pytest.raises(ModelFileError, match="state_dict"):
        SearchAgent.load(saved)


def test_bad_config_json(saved):
    cfg = saved.with_suffix(".json")
    cfg.write_text("{not json")
    with pytest.raises(ModelFileError, match="config"):
        SearchAgent.load(saved)
    cfg.write_text(json.dumps({**SMALL.to_json(), "colour": "blue"}))
    with pytest.raises(ModelFileError, match="unknown field"):
        SearchAgent.load(saved)
