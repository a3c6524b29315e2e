"""Builds the optional C kernels of the control layer (hexdoor_env/_fastpath.c); the rest: pyproject.toml.

``optional=True``: without a C compiler the install still succeeds and the env runs the numpy
reference (``hexdoor_env/fastpath.py``).  ``-ffp-contract=off`` keeps the compiler from fusing
products on its own, which would break the kernels' bit-identity with numpy.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "hexdoor_env._fastpath",
            sources=["hexdoor_env/_fastpath.c"],
            extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math"],
            optional=True,
        )
    ]
)
