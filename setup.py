"""Builds the optional C kernels of the control layer (hexdoor_env/_fastpath.c); the rest: pyproject.toml.

``optional=True``: without a C compiler the install still succeeds and the env runs the numpy
reference (``hexdoor_env/fastpath.py``).  ``-ffp-contract=off`` keeps the compiler from fusing
products on its own, which would break the kernels' bit-identity with numpy.
``depends`` names the generated header of the packed layouts (``hexdoor_env/_fastpath_layouts.h``,
from ``hexdoor_env/fastpath_layouts.py``): a change to it rebuilds the module, and setuptools ships
it in the sdist beside the C source.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "hexdoor_env._fastpath",
            sources=["hexdoor_env/_fastpath.c"],
            depends=["hexdoor_env/_fastpath_layouts.h"],
            extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math"],
            optional=True,
        )
    ]
)
