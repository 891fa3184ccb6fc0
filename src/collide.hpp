// kinserve's compiled self-collision checker (src/collide.cpp), registered into the `_core` module.
#pragma once

#include <pybind11/pybind11.h>

// Adds the ``Collider`` class to the module (called once from core.cpp's PYBIND11_MODULE).
void register_collider(pybind11::module_& m);
