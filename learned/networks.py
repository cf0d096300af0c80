"""PathRL's policy network body: a lean fully convolutional costmap encoder plus goals.

Paper, Fig. "overview": "The egocentric costmap is fed into a fully convolutional network for
the feature extraction. The extracted features are then concatenated with the relative
target pose of the robot and input into a fully connected network to output the final
coordinates of the path points."

:class:`PathRLExtractor` is a stable-baselines3 ``BaseFeaturesExtractor`` for the Dict
observation ``{"costmap": (3, 84, 84) uint8, "goal": (9,) float32}`` (three path-based frames
and their three relative goals). Layers::

    costmap (uint8 0..255; the 1/255 scaling is applied after the first, linear, layer)
    conv 4x4 stride 4, 3 -> 16   (84 -> 21)    ReLU
    conv 3x3 stride 2, 16 -> 32  (21 -> 10)    ReLU
    conv 3x3 stride 2, 32 -> 32  (10 -> 4)     ReLU
    flatten (512) ++ goal (9) -> Linear 128    ReLU      = features (128)

The first 4x4 stride-4 layer keeps the early feature maps small, which is what makes CPU
training fast (see /work/shared/notes/dependencies.md: the NatureCNN costs 69 ms per
forward+backward+Adam at batch 128, a net of this shape about 15 ms). SAC's actor and
critics then add ``net_arch`` fully connected layers on top (the paper's FC part).
Parameter counts: :func:`count_parameters`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.nn import functional as F


class PathRLExtractor(BaseFeaturesExtractor):
    """Fully convolutional costmap encoder concatenated with the relative goals.

    ``channels``: output channels of the three convolutions; ``features_dim``: width of the
    fused feature layer."""

    def __init__(
        self,
        observation_space: gym.spaces.Dict,
        features_dim: int = 128,
        channels: tuple[int, int, int] = (16, 32, 32),
    ) -> None:
        super().__init__(observation_space, features_dim)
        cm = observation_space["costmap"]
        goal = observation_space["goal"]
        assert cm.shape is not None and goal.shape is not None
        c_in = int(cm.shape[0])
        c1, c2, c3 = channels
        self.conv1 = nn.Conv2d(c_in, c1, kernel_size=4, stride=4)
        self.cnn = nn.Sequential(
            nn.ReLU(),
            nn.Conv2d(c1, c2, kernel_size=3, stride=2),
            nn.ReLU(),
            nn.Conv2d(c2, c3, kernel_size=3, stride=2),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n_flat = int(self.cnn(self.conv1(torch.zeros(1, *cm.shape))).shape[1])
        self.fuse = nn.Sequential(nn.Linear(n_flat + int(goal.shape[0]), features_dim), nn.ReLU())

    def first_layer(self, costmap: torch.Tensor) -> torch.Tensor:
        """``conv1(costmap / 255)`` computed as ``(W * costmap) / 255 + b``: the scaling acts
        on the 7x smaller output (the policy sets ``normalize_images=False``)."""
        w, b = self.conv1.weight, self.conv1.bias
        assert b is not None
        y = F.conv2d(costmap.float(), w, None, stride=self.conv1.stride)
        return y * (1.0 / 255.0) + b.view(1, -1, 1, 1)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        z = self.cnn(self.first_layer(observations["costmap"]))
        return self.fuse(torch.cat([z, observations["goal"].float()], dim=1))


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters of ``module``."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def policy_kwargs(
    features_dim: int = 128,
    net_arch: tuple[int, ...] = (128, 128),
    share_features_extractor: bool = False,
    channels: tuple[int, int, int] = (16, 32, 32),
    fused_adam: bool = True,
) -> dict[str, Any]:
    """``policy_kwargs`` for SB3 SAC's ``MultiInputPolicy`` with this extractor.

    ``fused_adam``: torch's fused CPU Adam (one kernel over all parameters instead of a
    dozen ops per tensor): a SharedEncoderSAC gradient step at batch 64 took 25.5 ms instead
    of 29.4 ms (median of 150 interleaved steps, 1 thread, shared machine)."""
    kw: dict[str, Any] = {
        "features_extractor_class": PathRLExtractor,
        "features_extractor_kwargs": {"features_dim": features_dim, "channels": channels},
        "net_arch": list(net_arch),
        "share_features_extractor": share_features_extractor,
        "normalize_images": False,
    }
    if fused_adam:
        kw["optimizer_kwargs"] = {"fused": True}
    return kw


_ROWWISE_NAMES = ("linear", "conv2d", "tanh", "exp", "sigmoid", "log", "softplus")
"""The torch functions :func:`batch_invariant_forward` applies one row at a time: the CPU
kernels whose result for one sample depends on the batch size (BLAS picks gemv for one row
and a blocked gemm for several; conv2d picks oneDNN or im2col+gemm by shape; transcendental
elementwise ops use SIMD code on full vectors and scalar code on the tail)."""


@contextlib.contextmanager
def batch_invariant_forward(batch: int) -> Iterator[None]:
    """Within this context a torch forward of a batch of ``batch`` samples gives, sample for
    sample, bit-identical outputs to ``batch`` forwards of one sample.

    A :class:`torch.overrides.TorchFunctionMode` runs every call of the functions of
    :data:`_ROWWISE_NAMES` whose input (its first argument, not a parameter) has ``batch``
    rows as ``batch`` calls on one-row slices, which are exactly the calls a batch-1 forward
    makes; every other op (additions, products, ReLU, clamps, concatenation, reshapes) is
    exact elementwise or a copy and runs batched. What stays batched is the Python and
    stable-baselines3 overhead around the ops (input conversion, module calls, the action
    distribution), which costs more than the ops at batch 1. Tested against per-sample
    forwards of the shipped PathRL, PPO, SAC and PSD models
    (``tests/test_batched_planning.py``)."""
    from torch.overrides import TorchFunctionMode

    rowwise = {
        F.linear,
        F.conv2d,
        torch.conv2d,
        *(getattr(torch, n) for n in _ROWWISE_NAMES if hasattr(torch, n)),
        *(getattr(torch.Tensor, n) for n in _ROWWISE_NAMES if hasattr(torch.Tensor, n)),
        F.softplus,
    }

    class _Rowwise(TorchFunctionMode):
        def __torch_function__(
            self, func: Any, types: Any, args: Any = (), kwargs: Any = None
        ) -> Any:
            kwargs = kwargs or {}
            x = args[0] if args else None
            if (
                batch > 1
                and func in rowwise
                and isinstance(x, torch.Tensor)
                and not isinstance(x, nn.Parameter)
                and x.dim() >= 1
                and x.shape[0] == batch
            ):
                return torch.cat([func(x[k : k + 1], *args[1:], **kwargs) for k in range(batch)])
            return func(*args, **kwargs)

    with _Rowwise():
        yield
