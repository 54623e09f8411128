"""Suite-wide settings: one torch thread. The tests' tensors are tiny, and on a shared
2-core machine OpenMP's thread start-up and contention dominate (seen: 0.09 s vs 8.6 s
for the same small optimisation loop). Fixture ``load_tool``: a ``tools/<name>.py``
script imported as a module."""
import importlib.util
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)

TOOLS = Path(__file__).resolve().parents[1] / 'tools'


@pytest.fixture
def load_tool():
    """``load_tool(name)`` -> the module of ``tools/<name>.py`` (tools are scripts, not a
    package)."""
    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, TOOLS / f'{name}.py')
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    return load
