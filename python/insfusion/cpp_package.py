"""Where the installed wheel keeps the C++ side: headers, the static library and the CMake
package files, inside the Python package (CMakeLists.txt installs them there under
scikit-build-core). `python -m insfusion --cmake-dir` prints the folder for insfusion_DIR."""
from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def cmake_dir() -> Path:
    """The folder holding insfusionConfig.cmake; an error when this install has none."""
    folder = PACKAGE_DIR / "lib" / "cmake" / "insfusion"
    if not (folder / "insfusionConfig.cmake").is_file():
        raise FileNotFoundError(
            f"no CMake package in {PACKAGE_DIR}: expected {folder / 'insfusionConfig.cmake'}, which a wheel "
            f"built by scikit-build-core installs (pip install . or the wheel; not a source checkout)")
    return folder
