from setuptools import find_packages, setup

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


package_dir, packages = _packages()
setup(package_dir=package_dir, packages=packages)
