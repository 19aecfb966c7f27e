"""Build the optional C BLF scanner; everything else is in pyproject.toml.

``optional=True``: without a C compiler the install still succeeds and vehest uses its numpy
BLF scanner (same results, slower; ``vehest_cli.io.blf.ACCELERATED`` says which is in use).
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension("vehest_cli.io._blfscan", ["vehest_cli/io/_blfscan.c"], optional=True,
                             extra_compile_args=["-O3"])])
