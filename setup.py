"""Packages for setuptools: roughnav's, plus the study files and stage graphs.

The study files (``studies/``) and stage graphs (``pipelines/``) live at the top of the
repository, where users read and edit them; a wheel carries them as the package data
``roughnav.studies`` and ``roughnav.pipelines``, so a non-editable install runs every named
study. Everything else is in ``pyproject.toml``.
"""

from setuptools import find_packages, setup

setup(
    packages=[
        *find_packages(include=["roughnav", "roughnav.*"]),
        "roughnav.studies",
        "roughnav.pipelines",
    ],
    package_dir={"roughnav.studies": "studies", "roughnav.pipelines": "pipelines"},
)
