"""Config loading shared by the converter (``converter_config``) and the bag importer
(``ros2_import``): an mmengine ``Config`` file with ``--cfg-options`` style overrides."""
import importlib.util
from pathlib import Path
from typing import Optional

#: where a non-editable install keeps the repository's configs/ (OpenMMLab's layout)
MIM_CONFIGS = ('.mim', 'configs')


def config_path(*parts: str) -> Path:
    """A file under the repository's ``configs/``: the checkout's (editable install, or
    run from the repository), else the copy a wheel installs as ``srcf_uav/.mim/configs``
    (found without importing the plugin)."""
    checkout = Path(__file__).resolve().parents[1] / 'configs'
    if checkout.is_dir():
        return checkout.joinpath(*parts)
    spec = importlib.util.find_spec('srcf_uav')
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(f'configs/{"/".join(parts)}: no checkout beside '
                                f'{Path(__file__).parent} and srcf_uav is not installed')
    return Path(list(spec.submodule_search_locations)[0]).joinpath(*MIM_CONFIGS, *parts)


def load_config(default_path, path=None, options: Optional[dict] = None):
    """The config at ``path`` (``default_path`` when None) with ``options``
    (``{'key': value}``, dotted keys allowed) merged in."""
    from mmengine.config import Config
    cfg = Config.fromfile(str(path or default_path))
    if options:
        cfg.merge_from_dict(dict(options))
    return cfg


def cfg_dict(cfg, default_path) -> dict:
    """A plain dict of ``cfg`` (a Config or a dict); ``None`` loads ``default_path``."""
    if cfg is None:
        cfg = load_config(default_path)
    return cfg.to_dict() if hasattr(cfg, 'to_dict') else dict(cfg)


__all__ = ['config_path', 'load_config', 'cfg_dict']
