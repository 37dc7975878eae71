"""One import name: the layers keep their folders at the repository root (``drivers/``,
``executive/``, ``calibration/``, ``fakes/``) and install as ``sdi_hw.drivers``, … so the wheel
holds exactly one top-level package. Everything else is in ``pyproject.toml``."""

from setuptools import find_packages, setup

LAYERS = ("drivers", "executive", "calibration", "fakes")

packages = find_packages(include=["sdi_hw", "sdi_hw.*"])
for layer in LAYERS:
    packages += [f"sdi_hw.{layer}"] + [f"sdi_hw.{layer}.{p}" for p in find_packages(layer)]

setup(
    packages=packages,
    package_dir={"sdi_hw": "sdi_hw", **{f"sdi_hw.{layer}": layer for layer in LAYERS}},
)
