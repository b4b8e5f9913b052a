"""The one compiled part: `svae_lab.deploy._rowkernel`, the streaming Detector's one-scan loop.

Built by `pip install -e .` (so `make install`) where a C compiler and Python's headers are;
optional: without them the install goes on and `Detector` runs every scan through ONNX Runtime
(`svae_lab.deploy.row_program.native_available()` says which).
"""

import platform

from setuptools import Extension, setup

# The robot installs the package on itself, so the kernel is compiled for the CPU it runs on.
TUNE = {"x86_64": ["-march=native"], "AMD64": ["-march=native"], "aarch64": ["-mcpu=native"]}

setup(
    ext_modules=[
        Extension(
            "svae_lab.deploy._rowkernel",
            ["src/svae_lab/deploy/_rowkernel.c"],
            extra_compile_args=["-O3", "-std=c11", *TUNE.get(platform.machine(), [])],
            optional=True,
        )
    ]
)
