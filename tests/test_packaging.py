"""The wheel, as a user installs it without the checkout: its file list, then an import
and one simulator + converter run from the installed files alone (outside the checkout,
the default converter config taken from the wheel's ``srcf_uav/.mim/configs``)."""
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ROOTS = {'srcf_uav': REPO / 'projects' / 'SRCF_UAV' / 'srcf_uav',
         'srcf_uav_converters': REPO / 'data_converters'}


@pytest.fixture(scope='module')
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp('wheel')
    subprocess.run([sys.executable, '-m', 'pip', 'wheel', '-q', '--no-deps',
                    '--no-build-isolation', '-w', str(out), str(REPO)], check=True,
                   cwd=out)
    found = list(out.glob('srcf_uav-*.whl'))
    assert len(found) == 1, found
    return found[0]


def test_wheel_file_list(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    tops = {n.split('/')[0] for n in names if not n.split('/')[0].endswith('.dist-info')}
    assert tops == {'srcf_uav', 'srcf_uav_converters'}          # no generic top-level name
    for name, folder in ROOTS.items():                          # every module of the tree
        for f in folder.rglob('*.py'):
            assert f'{name}/{f.relative_to(folder).as_posix()}' in names, f
    assert 'srcf_uav/evaluation/uav_metric.py' in names
    assert 'srcf_uav_converters/drone_models.json' in names
    for f in (REPO / 'configs').rglob('*.py'):
        assert f'srcf_uav/.mim/configs/{f.relative_to(REPO / "configs").as_posix()}' in names
    entry = next(n for n in names if n.endswith('entry_points.txt'))
    scripts = zipfile.ZipFile(wheel).read(entry).decode()
    for s in ('srcf-uav-simulate', 'srcf-uav-create-data', 'srcf-uav-import-bag'):
        assert s in scripts


def test_installed_wheel_imports_and_converts(wheel, tmp_path):
    site = tmp_path / 'site'
    subprocess.run([sys.executable, '-m', 'pip', 'install', '-q', '--no-deps', '--target',
                    str(site), str(wheel)], check=True)
    env = dict(os.environ, PYTHONPATH=str(site))     # ahead of the editable install
    work = tmp_path / 'work'                          # not the checkout
    work.mkdir()

    def py(*args):
        return subprocess.run([sys.executable, *args], cwd=work, env=env, check=True,
                              capture_output=True, text=True).stdout

    where = py('-c', 'import srcf_uav, srcf_uav_converters.converter_config as c; '
                     'from mmdet3d.registry import MODELS; '
                     'print(srcf_uav.__file__); print(c.DEFAULT_CONFIG); '
                     'print(MODELS.get("SRCFUAV").__name__)').split('\n')
    assert where[0].startswith(str(site)) and where[1].startswith(str(site))
    assert where[1].endswith('.mim/configs/converters/uav_default.py') and where[2] == 'SRCFUAV'
    sim_cfg = site / 'srcf_uav' / '.mim' / 'configs' / 'simulator' / 'uav_sim_small.py'
    py('-m', 'srcf_uav_converters.simulate', '--config', str(sim_cfg), '--out-dir', 'rec',
       '--num-recordings', '1', '--duration-s', '3', '--cfg-options',
       'image_size=[192,108]')
    out = py('-m', 'srcf_uav_converters.create_data', 'uav', '--root-path', 'rec',
             '--out-dir', 'data', '--cfg-options', 'split_ratios.train=1.0',
             'split_ratios.val=0.0', 'split_ratios.test=0.0')
    assert (work / 'data' / 'uav_infos_train.pkl').is_file(), out
    assert ' samples from ' in out


@pytest.mark.slow
def test_mim_train_outside_the_checkout(wheel, tmp_path):
    """A user's own config beside their data, inheriting the wheel's CPU config, with only
    ``custom_imports=dict(imports=['srcf_uav'])``: ``mim train mmdet3d`` trains it."""
    site = tmp_path / 'site'
    subprocess.run([sys.executable, '-m', 'pip', 'install', '-q', '--no-deps', '--target',
                    str(site), str(wheel)], check=True)
    sys.path.insert(0, str(REPO / 'tests' / 'test_datasets'))
    from _info_factory import make_fake_data_root
    make_fake_data_root(tmp_path / 'data', num_samples=2, split='train')
    base = site / 'srcf_uav' / '.mim' / 'configs' / 'srcf_uav' / \
        'srcf-uav-cpu_r18_4f_192x512_1e_uav.py'
    user = tmp_path / 'my_uav.py'
    user.write_text(f"_base_ = ['{base}']\ncustom_imports = dict(imports=['srcf_uav'])\n"
                    f"train_dataloader = dict(batch_size=1, num_workers=0, "
                    f"persistent_workers=False, dataset=dict(data_root='{tmp_path}/data/'))\n"
                    f"val_dataloader = dict(dataset=dict(data_root='{tmp_path}/data/', "
                    f"ann_file='uav_infos_train.pkl'))\n")
    mim = Path(sys.executable).parent / 'mim'
    env = dict(os.environ, PYTHONPATH=str(site), OMP_NUM_THREADS='1', MPLBACKEND='Agg')
    proc = subprocess.run([str(mim), 'train', 'mmdet3d', str(user), '--launcher', 'none',
                           '--work-dir', str(tmp_path / 'work')], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert (tmp_path / 'work' / 'epoch_1.pth').is_file(), out[-3000:]
    log = next((tmp_path / 'work').glob('*/*.log')).read_text()
    assert 'Epoch(train) [1][2/2]' in log
