"""Packaging hook: the metadata is in pyproject.toml; this only ships cases/ and postprocess/.

They stay at the top of the repository, where users and docs find them, and a wheel
carries copies inside the package (gridwaves/cases, gridwaves/postprocess) so that
``gridwaves run plunging_2d`` works after ``pip install gridwaves`` (gridwaves.shipped).
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SHIPPED = ("cases", "postprocess")


class BuildWithShippedFiles(build_py):
    def run(self):
        super().run()
        for folder in SHIPPED:
            if Path(folder).is_dir():  # an sdist made without them builds as before
                self.copy_tree(folder, str(Path(self.build_lib) / "gridwaves" / folder))


setup(cmdclass={"build_py": BuildWithShippedFiles})
