import shutil
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

# Metadata lives in setup.cfg; this file maps folders to import names and finds every
# subpackage, so a new one cannot be left out of the wheel.
PACKAGE_ROOTS = {                         # import name -> folder
    'srcf_uav': 'projects/SRCF_UAV/srcf_uav',
    'srcf_uav_converters': 'data_converters',
}


def _packages():
    dirs, names = {}, []
    for name, folder in PACKAGE_ROOTS.items():
        dirs[name] = folder
        names += [name] + [f'{name}.{sub}' for sub in find_packages(folder)]
    return dirs, names


class BuildWithConfigs(build_py):
    """A wheel also carries configs/ as srcf_uav/.mim/configs (OpenMMLab's layout, as
    mmdet3d ships its own), so the converters' default configs and the model configs'
    ``_base_`` files exist outside a checkout. An editable install reads the checkout's."""

    def run(self):
        super().run()
        if not getattr(self, 'editable_mode', False):
            dst = Path(self.build_lib, 'srcf_uav', '.mim', 'configs')
            shutil.rmtree(dst, ignore_errors=True)
            shutil.copytree(Path(__file__).parent / 'configs', dst,
                            ignore=shutil.ignore_patterns('__pycache__', '*.pyc'))


package_dir, packages = _packages()
setup(package_dir=package_dir, packages=packages, cmdclass={'build_py': BuildWithConfigs})
