import math

import pytest
import torch

from vexm_bt.search.optim import SharedRMSprop


def test_one_and_two_steps_by_hand():
    # theta = (1, -2), grad = (0.5, 1), alpha 0.9, eps 0.01, lr 0.1
    # step 1: g = 0.1 grad^2 = (0.025, 0.1)
    #   theta_0 = 1 - 0.1 * 0.5 / sqrt(0.035) = 1 - 0.26726 = 0.73274
    #   theta_1 = -2 - 0.1 * 1 / sqrt(0.11) = -2 - 0.30151 = -2.30151
    # step 2: g = 0.9 (0.025, 0.1) + 0.1 (0.25, 1) = (0.0475, 0.19)
    #   theta_0 = 0.73274 - 0.05 / sqrt(0.0575) = 0.73274 - 0.20851 = 0.52423
    theta = torch.nn.Parameter(torch.tensor([1.0, -2.0]))
    opt = SharedRMSprop([theta], lr=0.1, alpha=0.9, eps=0.01)
    theta.grad = torch.tensor([0.5, 1.0])
    opt.step()
    assert opt.state[theta]["square_avg"].tolist() == pytest.approx([0.025, 0.1])
    assert theta.tolist() == pytest.approx([1 - 0.05 / math.sqrt(0.035), -2 - 0.1 / math.sqrt(0.11)])
    assert theta[0].item() == pytest.approx(0.73274, abs=1e-5)
    opt.step()
    assert opt.state[theta]["square_avg"].tolist() == pytest.approx([0.0475, 0.19])
    assert theta[0].item() == pytest.approx(0.52423, abs=1e-5)


def test_statistics_are_in_shared_memory():
    theta = torch.nn.Parameter(torch.zeros(3))
    opt = SharedRMSprop([theta]).share_memory()
    assert opt.state[theta]["square_avg"].is_shared()


def test_parameters_without_gradient_are_left_alone():
    a, b = torch.nn.Parameter(torch.ones(2)), torch.nn.Parameter(torch.ones(2))
    opt = SharedRMSprop([a, b], lr=0.1)
    a.grad = torch.ones(2)
    opt.step()
    assert b.tolist() == [1.0, 1.0] and a[0].item() < 1.0


def test_set_lr_and_bad_settings():
    theta = torch.nn.Parameter(torch.zeros(1))
    opt = SharedRMSprop([theta], lr=0.1)
    opt.set_lr(0.0)
    theta.grad = torch.ones(1)
    opt.step()
    assert theta.item() == 0.0
    with pytest.raises(ValueError):
        SharedRMSprop([theta], alpha=1.0)
