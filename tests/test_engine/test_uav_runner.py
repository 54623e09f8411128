"""UAVRunner: a truncated or foreign checkpoint gives an error naming the file."""
import pytest
import torch
from mmengine.model import BaseModel

import srcf_uav  # noqa: F401
from srcf_uav.engine import CheckpointError, UAVRunner


class _Toy(BaseModel):
    def __init__(self):
        super().__init__()
        self.fc = torch.nn.Linear(2, 1)

    def forward(self, inputs=None, data_samples=None, mode='tensor'):
        return self.fc(inputs)


@pytest.fixture
def runner(tmp_path):
    return UAVRunner(model=_Toy(), work_dir=str(tmp_path / 'work'), default_scope='mmdet3d',
                     experiment_name=tmp_path.name)


def test_good_checkpoint_loads(runner, tmp_path):
    path = tmp_path / 'good.pth'
    torch.save({'state_dict': {'fc.weight': torch.ones(1, 2), 'fc.bias': torch.zeros(1)},
                'meta': {}}, path)
    runner.load_checkpoint(str(path))
    assert torch.equal(runner.model.fc.weight, torch.ones(1, 2))


def test_truncated_checkpoint_names_the_file(runner, tmp_path):
    good = tmp_path / 'good.pth'
    torch.save({'state_dict': runner.model.state_dict(), 'meta': {}}, good)
    bad = tmp_path / 'epoch_3.pth'
    bad.write_bytes(good.read_bytes()[:len(good.read_bytes()) // 2])
    with pytest.raises(CheckpointError, match=r'epoch_3\.pth: cannot read the checkpoint'):
        runner.load_checkpoint(str(bad))
    text = tmp_path / 'notes.pth'
    text.write_text('not a checkpoint')
    with pytest.raises(CheckpointError, match=r'notes\.pth: cannot read'):
        runner.load_checkpoint(str(text))


def test_weights_only_file_cannot_resume(runner, tmp_path):
    path = tmp_path / 'weights.pth'
    torch.save({'state_dict': runner.model.state_dict()}, path)   # no meta / optimizer
    with pytest.raises(CheckpointError, match=r"weights\.pth: cannot resume from it: no 'meta'"):
        runner.resume(str(path))
