"""Build of this package: its metadata, files and console scripts are in setup.cfg."""

from setuptools import setup

setup()
