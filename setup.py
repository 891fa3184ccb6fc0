"""The compiled batch core, ``app.kinematics._core`` (src/core.cpp), built against the Pinocchio C++ library.

Everything else about the package is in pyproject.toml. The headers and libraries come from the build
requirements there: ``libpinocchio`` (the library inside the ``pin`` wheel, at the exact version the service
runs with: its SONAME carries no version), ``libcoal`` (likewise, the collision library under ``coal``),
``cmeel-eigen`` (Eigen's headers) and ``cmeel-boost``; each wheel
installs them under its ``cmeel.prefix/``. Pinocchio's CMake package cannot be used from there (it asks for
urdfdom's CMake files), so the include and link settings are spelled out. The self-collision checker
(src/collide.cpp, in the same module) links Pinocchio's collision library and coal, both in the ``pin`` wheel's
dependencies' ``cmeel.prefix/lib`` (``libpinocchio_collision``, ``coal``), with the definitions their CMake
targets give (``PINOCCHIO_WITH_COLLISION``, coal's octomap flags), for both files, so that both see one layout of
Pinocchio's types.

At run time the module finds ``libpinocchio_default.so`` because :mod:`app.kinematics.core` imports
``pinocchio`` first (which loads it), and through an rpath to the installed ``cmeel.prefix/lib`` beside
``app/`` in site-packages.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

from pybind11.setup_helpers import Pybind11Extension, build_ext
from setuptools import setup


def cmeel_prefix(distribution: str) -> Path:
    """The ``cmeel.prefix`` folder a build requirement installed its files into."""
    prefix = Path(str(importlib.metadata.distribution(distribution).locate_file("cmeel.prefix")))
    if not prefix.is_dir():
        raise RuntimeError(f"{distribution} has no cmeel.prefix/ at {prefix}: install the build requirements of pyproject.toml")
    return prefix


pinocchio, eigen, boost = (cmeel_prefix(d) for d in ("libpinocchio", "cmeel-eigen", "cmeel-boost"))
coal, octomap = (cmeel_prefix(d) for d in ("libcoal", "cmeel-octomap"))  # libpinocchio's requirements (collide.cpp)
if not (pinocchio / "include" / "pinocchio" / "multibody.hpp").is_file():
    raise RuntimeError(f"no Pinocchio headers under {pinocchio}/include")

core = Pybind11Extension(
    "app.kinematics._core",
    ["src/core.cpp", "src/collide.cpp"],
    depends=["src/checks.hpp", "src/collide.hpp", "src/threads.hpp"],  # a change to a header rebuilds the module
    cxx_std=17,
    include_dirs=sorted({str(p / "include") for p in (pinocchio, boost, coal, octomap)} | {str(eigen / "include" / "eigen3")}),
    library_dirs=sorted({str(p / "lib") for p in (pinocchio, boost, coal)}),
    libraries=["pinocchio_default", "pinocchio_collision", "coal", "boost_serialization"],
    define_macros=[
        # as Pinocchio's own build: without the Boost limits boost::variant (the joint model) does not compile
        ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
        ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
        ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
        ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
        # call the library's compiled algorithms (the code the Python bindings run), not fresh instances
        ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", None),
        # as pinocchio::pinocchio_collision's and coal::coal's CMake targets (libcoal 3.0.3 is built with octomap 1.10)
        ("PINOCCHIO_WITH_COLLISION", None),
        ("COAL_HAS_OCTOMAP", None),
        ("COAL_HAVE_OCTOMAP", None),
        ("OCTOMAP_MAJOR_VERSION", "1"),
        ("OCTOMAP_MINOR_VERSION", "10"),
        ("OCTOMAP_PATCH_VERSION", "0"),
        ("NDEBUG", None),
    ],
    # -ffp-contract=off: no fused multiply-adds in this file's own arithmetic (placements), whatever CFLAGS say
    extra_compile_args=["-O3", "-ffp-contract=off"],
    # app/kinematics/_core*.so → site-packages/cmeel.prefix/lib
    runtime_library_dirs=["$ORIGIN/../../cmeel.prefix/lib"],
    # without a C++ compiler the install goes on without it: the numpy path computes (GET /health: "core": "numpy");
    # CI sets KINSERVE_REQUIRE_CORE=1, so there a failed build fails the tests of the compiled core
    optional=True,
)

setup(ext_modules=[core], cmdclass={"build_ext": build_ext})
