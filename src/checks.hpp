// Checks the compiled core's translation units share (src/core.cpp, src/collide.cpp).
#pragma once

#include <pybind11/numpy.h>

#include <initializer_list>
#include <string>

#include "pinocchio/multibody.hpp"

namespace kinserve {

// Why ``model`` cannot be computed with (an empty string when it can): every joint's sizes and indices
// must agree with the model's tables, which the archive carries separately from the joints.
inline std::string model_problem(const pinocchio::Model& model) {
  if (model.njoints < 1 || static_cast<int>(model.joints.size()) != model.njoints) return "joint count";
  int nvExtended = 0;
  for (int j = 1; j < model.njoints; ++j) {
    const auto& joint = model.joints[static_cast<size_t>(j)];
    const std::string name = model.names[static_cast<size_t>(j)];
    if (joint.nq() != model.nqs[j] || joint.nv() != model.nvs[j] || joint.idx_q() != model.idx_qs[j] ||
        joint.idx_v() != model.idx_vs[j])
      return "joint '" + name + "' disagrees with the model's configuration tables";
    if (joint.nvExtended() != model.nvExtendeds[j] || joint.idx_vExtended() != model.idx_vExtendeds[j] ||
        joint.nvExtended() < 0)
      return "joint '" + name + "' disagrees with the model's extended tangent tables";
    nvExtended += joint.nvExtended();
  }
  if (nvExtended != model.nvExtended) return "extended tangent size";
  return "";
}

// ValueError unless ``a`` has exactly ``shape``, naming it ``name``.
inline void check_shape(const pybind11::array& a, std::initializer_list<pybind11::ssize_t> shape, const char* name) {
  if (a.ndim() != static_cast<pybind11::ssize_t>(shape.size()))
    throw pybind11::value_error(std::string(name) + " has the wrong number of dimensions");
  pybind11::ssize_t k = 0;
  for (pybind11::ssize_t n : shape) {
    if (a.shape(k) != n) throw pybind11::value_error(std::string(name) + " has the wrong shape");
    ++k;
  }
}

}  // namespace kinserve
