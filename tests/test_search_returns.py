import math

import pytest
import torch

from vexm_bt.search.returns import actor_loss, advantages, chosen_log_probs, critic_loss, discounted_returns, entropy


def test_n_step_returns_bootstrapped_from_the_value():
    # gamma 0.5, rewards 1, 0, 2, V(s_3) = 10:
    # R_2 = 2 + 0.5 * 10 = 7;  R_1 = 0 + 0.5 * 7 = 3.5;  R_0 = 1 + 0.5 * 3.5 = 2.75
    r = discounted_returns(torch.tensor([1.0, 0.0, 2.0]), 10.0, 0.5)
    assert r.tolist() == pytest.approx([2.75, 3.5, 7.0])


def test_terminal_last_step_ignores_the_bootstrap():
    # the episode ended after step 2: R_2 = 2;  R_1 = 0 + 0.5 * 2 = 1;  R_0 = 1 + 0.5 * 1 = 1.5
    r = discounted_returns(torch.tensor([1.0, 0.0, 2.0]), 10.0, 0.5, torch.tensor([False, False, True]))
    assert r.tolist() == pytest.approx([1.5, 1.0, 2.0])


def test_episode_end_inside_the_rollout_stops_the_return():
    # ends after step 1, a new episode runs step 2 and is cut, V = 4:
    # R_2 = 1 + 0.5 * 4 = 3;  R_1 = 1 (nothing past the end);  R_0 = 1 + 0.5 * 1 = 1.5
    r = discounted_returns(torch.ones(3), 4.0, 0.5, torch.tensor([False, True, False]))
    assert r.tolist() == pytest.approx([1.5, 1.0, 3.0])


def test_returns_of_lockstep_episodes_are_per_column():
    rewards = torch.tensor([[1.0, 1.0], [0.0, 1.0], [2.0, 1.0]])
    dones = torch.tensor([[False, False], [False, True], [True, False]])
    r = discounted_returns(rewards, torch.tensor([10.0, 4.0]), 0.5, dones)
    assert r[:, 0].tolist() == pytest.approx([1.5, 1.0, 2.0])
    assert r[:, 1].tolist() == pytest.approx([1.5, 1.0, 3.0])


def test_advantages_are_returns_minus_values_and_carry_no_gradient():
    values = torch.tensor([2.0, 4.0], requires_grad=True)
    adv = advantages(torch.tensor([2.75, 3.5]), values)
    assert adv.tolist() == pytest.approx([0.75, -0.5])
    assert not adv.requires_grad


def test_entropy_of_given_distributions():
    # pi = (1/2, 1/4, 1/4): H = -(1/2 ln 1/2 + 2 * 1/4 ln 1/4) = 1/2 ln 2 + 1/2 ln 4 = 1.5 ln 2 = 1.0397
    logits = torch.log(torch.tensor([[0.5, 0.25, 0.25]]))
    assert entropy(logits).item() == pytest.approx(1.5 * math.log(2))
    # uniform over the 8 actions: ln 8; a certain action: 0
    assert entropy(torch.zeros(1, 8)).item() == pytest.approx(math.log(8))
    assert entropy(torch.tensor([[50.0, 0.0, 0.0]])).item() == pytest.approx(0.0, abs=1e-6)


def test_actor_loss_by_hand():
    # two steps with pi = (1/2, 1/4, 1/4); actions 0 then 1; advantages 2 then -1; beta 0.1
    # sum log pi(a) A = 2 ln(1/2) - ln(1/4) = -2 ln 2 + 2 ln 2 = 0
    # entropy bonus: 0.1 * 2 * 1.5 ln 2;  loss = -(0 + 0.3 ln 2) = -0.2079
    logits = torch.log(torch.tensor([[0.5, 0.25, 0.25], [0.5, 0.25, 0.25]]))
    loss = actor_loss(logits, torch.tensor([0, 1]), torch.tensor([2.0, -1.0]), 0.1)
    assert loss.item() == pytest.approx(-0.3 * math.log(2))
    assert chosen_log_probs(logits, torch.tensor([0, 1])).tolist() == pytest.approx([math.log(0.5), math.log(0.25)])


def test_actor_loss_gradient_raises_the_taken_action_with_positive_advantage():
    logits = torch.zeros(1, 3, requires_grad=True)
    actor_loss(logits, torch.tensor([2]), torch.tensor([1.0]), 0.0).backward()
    # d/dz (-log softmax_2) = softmax - onehot = (1/3, 1/3, -2/3)
    assert logits.grad[0].tolist() == pytest.approx([1 / 3, 1 / 3, -2 / 3])


def test_critic_loss_by_hand():
    # 1/2 ((2 - 1)^2 + (0 - 2)^2) = 2.5; gradient dL/dV = V - R = (-1, 2)
    values = torch.tensor([1.0, 2.0], requires_grad=True)
    loss = critic_loss(values, torch.tensor([2.0, 0.0]))
    assert loss.item() == pytest.approx(2.5)
    loss.backward()
    assert values.grad.tolist() == pytest.approx([-1.0, 2.0])
