"""One A3C actor-learner: roll out n steps with a local copy of the model, then update the shared one (Hogwild).

A worker steps ``envs_per_worker`` environments in lockstep so that one forward pass of
the network serves them all; each keeps its own LSTM state, zeroed when its episode ends.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from vexm_bt.search.config import SearchConfig
from vexm_bt.search.env import SearchEnv
from vexm_bt.search.model import SearchNet, observation_tensors
from vexm_bt.search.optim import SharedRMSprop
from vexm_bt.search.returns import actor_loss, advantages, critic_loss, discounted_returns, entropy
from vexm_bt.search.scene import SceneCache


def make_env(config: SearchConfig, layout_seeds=None, cache: SceneCache | None = None) -> SearchEnv:
    """The environment a config describes, over the training layouts unless told others."""
    seeds = config.layout_seeds() if layout_seeds is None else layout_seeds
    return SearchEnv(layout_seeds=seeds, starts=config.starts, cache=cache, **config.env_kwargs())


def _stack(observations: list[dict]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return (
        torch.from_numpy(np.stack([o["map"] for o in observations])),
        torch.from_numpy(np.stack([o["prev_action"] for o in observations])),
        torch.from_numpy(np.stack([o["target"] for o in observations])),
    )


def progress(config: SearchConfig, steps: int, started: float | None) -> float:
    """How far training is, 0 to 1: by steps, or by the wall-clock budget if that is further on."""
    done = steps / config.total_steps
    if config.time_limit_s > 0 and started is not None:
        done = max(done, (time.time() - started) / config.time_limit_s)
    return min(done, 1.0)


def worker(
    rank: int,
    config: SearchConfig,
    shared_model: SearchNet,
    counter,
    lock,
    optimiser: SharedRMSprop,
    log_queue=None,
    stop=None,
    seed_offset: int = 0,
    started: float | None = None,
) -> None:
    """Train until the shared step ``counter`` reaches ``config.total_steps``, the time budget is spent or ``stop`` is set.

    Args:
        rank: this worker's index; it seeds everything with ``config.seed + rank`` (+ ``seed_offset`` on resume).
        counter: a shared integer (``multiprocessing.Value``) of environment steps over all workers.
        lock: guards ``counter``.
        log_queue: where to put one dict per update (losses, steps) and per finished episode.
        stop: an ``Event`` that ends the worker early.
        started: ``time.time()`` when training began, for ``config.time_limit_s`` (the worker's own start if None).
    """
    started = time.time() if started is None else started
    torch.set_num_threads(1)  # the workers are the parallelism: one core each
    seed = config.seed + rank + seed_offset
    torch.manual_seed(seed)
    np.random.seed(seed)
    cache = SceneCache()
    envs = [make_env(config, cache=cache) for _ in range(config.envs_per_worker)]
    n_env = len(envs)
    env_seeds = np.random.SeedSequence(seed).generate_state(n_env)
    obs = [env.reset(seed=int(s))[0] for env, s in zip(envs, env_seeds)]
    model = SearchNet.from_config(config)
    model.train()
    state = model.initial_state(n_env)
    first = torch.ones(n_env, dtype=torch.bool)  # which environments begin an episode at the next step
    lengths, returns_so_far = [0] * n_env, [0.0] * n_env

    while progress(config, counter.value, started) < 1.0 and not (stop is not None and stop.is_set()):
        model.load_state_dict(shared_model.state_dict())
        start_state = (state[0].detach(), state[1].detach())
        maps, prevs, targets, firsts, actions, rewards, dones = [], [], [], [], [], [], []
        # act without a graph; the update below recomputes the rollout in one batch with the same weights
        with torch.no_grad():
            for _ in range(config.n_steps):
                m, p, g = _stack(obs)
                keep = (~first).float().unsqueeze(1)
                logits, _, state = model(m, p, g, (state[0] * keep, state[1] * keep))
                action = torch.multinomial(torch.softmax(logits, dim=1), 1).squeeze(1)
                maps.append(m)
                prevs.append(p)
                targets.append(g)
                firsts.append(first)
                actions.append(action)
                reward = torch.zeros(n_env)
                done = torch.zeros(n_env, dtype=torch.bool)
                first = torch.zeros(n_env, dtype=torch.bool)
                for i, env in enumerate(envs):
                    o, r, terminated, truncated, info = env.step(int(action[i]))
                    lengths[i] += 1
                    returns_so_far[i] += r
                    if truncated and not terminated:
                        # cut off by the step limit, which the state does not show: the search would go on, so
                        # fold gamma V(s_{t+1}) into this reward and end the return here
                        r += config.gamma * float(model(*observation_tensors(o), (state[0][i : i + 1], state[1][i : i + 1]))[1])
                    if terminated or truncated:
                        if log_queue is not None:
                            log_queue.put(
                                {
                                    "rank": rank,
                                    "episode": True,
                                    "found": bool(terminated),
                                    "length": lengths[i],
                                    "return": returns_so_far[i],
                                    "start": info["start"],
                                }
                            )
                        lengths[i], returns_so_far[i] = 0, 0.0
                        o, _ = env.reset()
                        first[i] = True
                        done[i] = True
                    obs[i] = o
                    reward[i] = r
                rewards.append(reward)
                dones.append(done)
            m, p, g = _stack(obs)
            keep = (~first).float().unsqueeze(1)
            bootstrap = model(m, p, g, (state[0] * keep, state[1] * keep))[1]

        logits, values, _ = model.unroll(
            torch.stack(maps), torch.stack(prevs), torch.stack(targets), start_state, torch.stack(firsts)
        )
        returns = discounted_returns(torch.stack(rewards), bootstrap, config.gamma, torch.stack(dones))
        adv = advantages(returns, values)
        # summed over the rollout as in A3C, averaged over the lockstep environments
        policy_loss = actor_loss(logits, torch.stack(actions), adv, config.entropy_beta) / n_env
        value_loss = critic_loss(values, returns) / n_env
        loss = policy_loss + config.value_coef * value_loss

        model.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
        steps_done = len(rewards) * n_env
        with lock:
            counter.value += steps_done
            total = counter.value
        if config.anneal_lr:
            optimiser.set_lr(config.lr * (1.0 - progress(config, total, started)))
        for shared, local in zip(shared_model.parameters(), model.parameters()):
            shared.grad = local.grad  # Hogwild: no lock around the shared update
        optimiser.step()

        if log_queue is not None:
            log_queue.put(
                {
                    "rank": rank,
                    "steps": total,
                    "loss": loss.item(),
                    "policy_loss": policy_loss.item(),
                    "value_loss": value_loss.item(),
                    "entropy": entropy(logits.detach()).mean().item(),
                }
            )
