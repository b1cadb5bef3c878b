"""The paper's MLP (II-C), as a torch module for training.

Inference does not use this module: :mod:`forcealign.learn.ensemble` runs the
same layers in numpy, stacked across ensemble members, which is what makes a
single-sample prediction cheap enough for the control loop.
"""

from __future__ import annotations

import torch
from torch import nn

from forcealign.learn.config import NetworkConfig, layer_shapes

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "gelu": nn.GELU}


class MisalignmentMLP(nn.Module):
    def __init__(self, config: NetworkConfig, n_inputs: int, n_outputs: int = 3):
        super().__init__()
        linears = [nn.Linear(i, o) for o, i in layer_shapes(config, n_inputs, n_outputs)]
        self.layers = nn.ModuleList(linears)
        self.activation = ACTIVATIONS[config.activation]()
        for layer in linears:
            # Paper: xavier_uniform_ on the weights, also what makes ensemble members differ.
            # It says nothing of biases; zero keeps the initial output at the target mean.
            nn.init.xavier_uniform_(layer.weight)
            nn.init.zeros_(layer.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers[:-1]:
            x = self.activation(layer(x))
        return self.layers[-1](x)
