"""The double-DQN math as pure functions (paper equation 2)."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def double_dqn_targets(
    rewards: torch.Tensor,
    dones: torch.Tensor,
    next_q_online: torch.Tensor,
    next_q_target: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """y = r + gamma * (1 - done) * Q_target(s', argmax_a Q_online(s', a), g)."""
    best = next_q_online.argmax(dim=1, keepdim=True)
    bootstrap = next_q_target.gather(1, best).squeeze(1)
    return rewards + gamma * (1.0 - dones.float()) * bootstrap


def td_loss(
    q: torch.Tensor, actions: torch.Tensor, targets: torch.Tensor, kind: str = "huber"
) -> torch.Tensor:
    """TD loss of the taken actions' Q-values against fixed targets (huber or mse)."""
    taken = q.gather(1, actions.long().unsqueeze(1)).squeeze(1)
    if kind == "mse":
        return F.mse_loss(taken, targets.detach())
    return F.smooth_l1_loss(taken, targets.detach())


def soft_update(target: torch.nn.Module, online: torch.nn.Module, tau: float) -> None:
    """target <- tau * online + (1 - tau) * target."""
    with torch.no_grad():
        # lerp_ is one pass over each tensor (t + tau * (o - t)); mul_ then add_ is two.
        torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)
        for t, o in zip(target.buffers(), online.buffers(), strict=True):
            t.copy_(o)


def hard_update(target: torch.nn.Module, online: torch.nn.Module) -> None:
    """target <- online."""
    target.load_state_dict(online.state_dict())
