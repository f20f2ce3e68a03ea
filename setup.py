"""Packaging beyond pyproject.toml: ``models/`` and ``fmus/`` travel in the wheel.

They stay at the top of the repository, where users look for them; setuptools'
``package_dir`` maps them into the package at build time, as ``onorbit_cosim/_data/models``
and ``onorbit_cosim/_data/fmus`` (package data: the sdist carries them too, and nothing is
copied or linked in the source tree). At run time :mod:`onorbit_cosim.resources` finds them
in either place. Metadata, dependencies and the console script are in pyproject.toml.

Folders holding only data (the scenarios, the models, the C sources) are listed as
namespace packages, which is how setuptools wants data folders to be declared.

Why this mechanism: it is plain setuptools configuration (no build code), editable
installs keep working (the editable finder maps the same folders), and the files land
inside the package, where the code finds them from its own ``__file__``. The others were
worse: ``data_files`` install under ``sys.prefix/share``, a place that depends on the
install scheme (venv, ``--user``, ``--target``) and that the package cannot find reliably;
symbolic links into the package are not portable and sdists store them inconsistently; a
custom ``build_py`` that copies the folders is code in the build; moving the folders into
the package hides them from users of the repository.
"""

from setuptools import find_namespace_packages, setup

#: package in the wheel -> folder of the repository
DATA = {"onorbit_cosim._data.models": "models", "onorbit_cosim._data.fmus": "fmus"}
SKIP = ["*__pycache__*"]


def data_packages(package: str, folder: str) -> list[str]:
    """``package`` and one package per subfolder of ``folder``."""
    return [package] + [f"{package}.{p}" for p in find_namespace_packages(folder, exclude=SKIP)]


packages = find_namespace_packages(include=["onorbit_cosim", "onorbit_cosim.*"], exclude=SKIP)
package_data = {"onorbit_cosim.scenarios": ["*.yaml"],
                "onorbit_cosim.scenarios.campaigns": ["*.yaml"],
                "onorbit_cosim.cosim": ["fmu_step.c", "master_loop.c"]}  # compiled on first use
for pkg, folder in DATA.items():
    for p in data_packages(pkg, folder):
        packages.append(p)
        package_data[p] = ["*"]  # every file: URDF, meshes, READMEs, C sources

setup(packages=packages, package_dir=DATA, package_data=package_data)
