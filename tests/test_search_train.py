import dataclasses
import json

import pytest
import torch

from vexm_bt.search.agent import SearchAgent
from vexm_bt.search.config import SearchConfig
from vexm_bt.search.evaluate import evaluate
from vexm_bt.search.model import SearchNet
from vexm_bt.search.optim import SharedRMSprop
from vexm_bt.search.train import RESUME, WEIGHTS, _load_resume, _save_resume, train, write_manifest

# a budget that only proves the machinery: two Hogwild workers, a few hundred steps
TINY = SearchConfig(
    total_steps=300,
    workers=2,
    envs_per_worker=2,
    n_steps=5,
    hidden=32,
    channels=(8, 8, 8),
    train_layouts=2,
    eval_every=10**9,
    eval_episodes=4,
)


def test_two_workers_train_a_few_hundred_steps_resuming_and_the_checkpoint_loads(tmp_path):
    # an interrupted run left a resume file at step 100: training carries on from there to 300
    torch.manual_seed(TINY.seed)
    start = SearchNet.from_config(TINY)
    history = [{"steps": 100, "wall_s": 1.0, "success": 0.0, "mean_steps": 30.0, "mean_steps_all": 30.0, "loss": None}]
    _save_resume(
        tmp_path / RESUME,
        TINY,
        start,
        SharedRMSprop(start.parameters()),
        {"steps": 100, "wall_s": 1.0, "best": 30.0, "history": json.dumps(history)},
    )

    summary = train(TINY, tmp_path, progress=False)
    assert summary["steps"] >= TINY.total_steps and summary["history"][0] == history[0]
    assert summary["wall_s"] > 1.0
    assert summary["updates"] > 0 and summary["loss_finite"]
    assert summary["mean_loss"] is not None and abs(summary["mean_loss"]) < 1e6
    assert (tmp_path / WEIGHTS).is_file() and not (tmp_path / RESUME).exists()
    assert SearchConfig.load(tmp_path / "search_policy.json") == TINY

    agent = SearchAgent.load(tmp_path / WEIGHTS)
    torch.manual_seed(TINY.seed)
    initial = SearchNet.from_config(TINY).state_dict()
    # the workers' updates reached the shared weights that were saved
    assert any(not torch.equal(initial[k], v) for k, v in agent.model.state_dict().items())

    result = evaluate(agent, episodes=1, starts=("fell", "person_moved"))
    assert set(result) >= {"policy", "random", "scan", "episodes"}
    assert result["episodes"] == 2 and set(result["policy"]["by_start"]) == {"fell", "person_moved"}
    assert 0.0 <= result["policy"]["success"] <= 1.0
    json.dumps(result)  # --json ready

    manifest = json.loads(write_manifest(tmp_path, "python -m vexm_bt.search.train --out x", TINY, summary, result).read_text())
    assert len(manifest["sha256"]) == 64 and manifest["seed"] == TINY.seed and manifest["metrics"]["episodes"] == 2


def test_resume_state_round_trips_and_refuses_other_settings(tmp_path):
    model = SearchNet.from_config(TINY)
    opt = SharedRMSprop(model.parameters())
    for p in model.parameters():
        opt.state[p]["square_avg"].fill_(0.5)
    _save_resume(tmp_path / RESUME, TINY, model, opt, {"steps": 120, "wall_s": 3.0, "best": 9.0, "history": "[]"})

    again = SearchNet.from_config(TINY)
    opt2 = SharedRMSprop(again.parameters())
    # a longer budget may resume; another network may not
    saved = _load_resume(tmp_path / RESUME, dataclasses.replace(TINY, total_steps=600), again, opt2)
    assert saved["steps"] == 120
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), again.state_dict().values()))
    assert all((opt2.state[p]["square_avg"] == 0.5).all() for p in again.parameters())
    with pytest.raises(ValueError, match="lr"):
        _load_resume(tmp_path / RESUME, dataclasses.replace(TINY, lr=1.0), again, opt2)


def test_a_fine_tune_starts_from_the_weights_it_is_given_and_refuses_another_network(tmp_path, monkeypatch):
    from vexm_bt.errors import ModelFileError
    from vexm_bt.search import train as training

    start = tmp_path / "start"
    start.mkdir()
    net = SearchNet.from_config(TINY)
    torch.save(net.state_dict(), start / WEIGHTS)
    TINY.save(start / WEIGHTS.replace(".pt", ".json"))
    with pytest.raises(ModelFileError, match="not the one this config describes"):
        train(dataclasses.replace(TINY, hidden=16), tmp_path / "other", progress=False, init=start / WEIGHTS)
    loaded = {}

    class Stop(Exception):
        pass

    def no_workers(model, *args, **kwargs):  # the weights are in the model before any worker starts
        loaded.update({k: v.clone() for k, v in model.state_dict().items()})
        raise Stop

    monkeypatch.setattr(training.SearchNet, "share_memory", no_workers)
    with pytest.raises(Stop):
        train(TINY, tmp_path / "same", progress=False, init=start / WEIGHTS)
    assert all(torch.equal(loaded[k], v) for k, v in net.state_dict().items())


def test_a_fine_tunes_manifest_names_the_weights_it_started_from(tmp_path):
    import hashlib

    from vexm_bt.search.train import init_record

    start = tmp_path / "start.pt"
    start.write_bytes(b"weights")
    assert init_record(None) == {}
    assert init_record(start) == {"init": {"file": str(start), "sha256": hashlib.sha256(b"weights").hexdigest()}}
    assert init_record(tmp_path / "gone.pt")["init"]["sha256"] is None
