"""Config loading shared by the converter (``converter_config``) and the bag importer
(``ros2_import``): an mmengine ``Config`` file with ``--cfg-options`` style overrides."""
from typing import Optional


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


__all__ = ['load_config', 'cfg_dict']
