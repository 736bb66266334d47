"""Build hook: install ``mitsuba_shade_llvm.pth`` into site-packages.

Everything else about the package is declared in ``pyproject.toml``. The
``.pth`` file makes every interpreter of the environment run
``_mitsuba_shade_llvm_hook`` at start-up (see that module for why), whether
``mitsuba`` or ``mitsuba_shade`` is imported first. setuptools has no
declarative way to put a file at the top of ``site-packages``, so ``build_py``
copies it there, for wheels and editable installs alike.
"""

import os

from setuptools import setup
from setuptools.command.build_py import build_py

PTH = "mitsuba_shade_llvm.pth"


class build_py_with_pth(build_py):
    def run(self):
        super().run()
        # A wheel holds what build_py leaves in build_lib; an editable install
        # (pip install -e) links the sources instead and discards build_lib, but
        # installs whatever lies in install_lib, the unpacked editable wheel.
        target = self.get_finalized_command("install").install_lib if self.editable_mode else self.build_lib
        self.copy_file(os.path.join("src", PTH), os.path.join(target, PTH), preserve_mode=0)

    def get_outputs(self, include_bytecode=1):
        return super().get_outputs(include_bytecode) + [os.path.join(self.build_lib, PTH)]


setup(cmdclass={"build_py": build_py_with_pth})
