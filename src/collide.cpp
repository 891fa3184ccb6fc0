// kinserve's compiled self-collision checker: Pinocchio's computeCollisions over a whole batch of
// configurations, in C++, with the GIL released and the batch split over threads.
//
// The robot's model crosses over as `model.saveToString()` (as the Core's does: loaded, then cast, which
// rebuilds mimic joints whole, and checked joint by joint against the model's size tables; see the top of
// core.cpp), and its collision model as `GeometryModel.saveToBinary(StreamBuffer)`: Boost's binary archive,
// which restores every double bit for bit (meshes' vertices, triangles and BVH nodes, placements, the pair
// list). The text archive restores them exactly too, but at ~1.5 kB a mesh triangle (590 MB and 9 s for
// so101's meshes) against the binary's ~0.5 kB.
//
// Each thread has its own pinocchio::Data and GeometryData and calls
// `computeCollisions(model, data, geometry, geometry_data, q, stop)` per configuration, the library's compiled
// instantiation, which the Python bindings call too: the same placements, the same coal requests (Pinocchio's
// own defaults, the request's security margin) and so the same flags as the Python loop of
// app/kinematics/collision.py's `check`. A pair's check reads only its two shapes' placements and its own
// request (each check starts cold: see Workspace), so the pairs left out (inactive) change no other pair's
// answer, and the answer of a configuration is the same whatever the thread or the configurations before it.
#include "collide.hpp"
#include "checks.hpp"
#include "threads.hpp"

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <boost/archive/binary_iarchive.hpp>
#include <boost/iostreams/device/array.hpp>
#include <boost/iostreams/stream_buffer.hpp>

#include "coal/config.hh"

#include "pinocchio/collision/collision.hpp"
#include "pinocchio/multibody.hpp"
#include "pinocchio/serialization.hpp"

namespace py = pybind11;

namespace {

using kinserve::check_shape;
using kinserve::model_problem;
using kinserve::thread_count;

using Model = pinocchio::Model;
using Data = pinocchio::Data;
using GeometryModel = pinocchio::GeometryModel;
using GeometryData = pinocchio::GeometryData;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using Bools = py::array_t<bool, py::array::c_style | py::array::forcecast>;
using BoolOut = py::array_t<bool, py::array::c_style>;  // written in place: never a converted copy

constexpr py::ssize_t kChunk = 8;  // configurations a thread takes at a time (the panda's meshes: ~0.4 ms of checks)


// Why ``geometry`` cannot be checked on ``model`` (an empty string when it can).
std::string geometry_problem(const Model& model, const GeometryModel& geometry) {
  if (static_cast<size_t>(geometry.ngeoms) != geometry.geometryObjects.size()) return "geometry count";
  for (const auto& object : geometry.geometryObjects) {
    if (object.parentJoint >= static_cast<size_t>(model.njoints)) return "shape '" + object.name + "' is fixed to no joint of the model";
    if (!object.geometry) return "shape '" + object.name + "' has no geometry";
  }
  for (const auto& pair : geometry.collisionPairs)
    if (pair.first >= geometry.geometryObjects.size() || pair.second >= geometry.geometryObjects.size() || pair.first == pair.second)
      return "a collision pair names no shape";
  return "";
}


// One thread's room: a Data and a GeometryData of the checker's models, and one configuration. Its pair checks
// start cold: Pinocchio's GeometryData warm-starts each pair's GJK from where its previous check ended
// (enable_cached_gjk_guess, the request's guess updated from each result), so a check near contact could answer
// differently after other configurations (another thread's share of the batch); cold, a pair's flag depends on
// its placements and request alone. app/kinematics/collision.py's `geometry_data` makes the Python loop's the same.
struct Workspace {
  Workspace(const Model& model, const GeometryModel& geometry) : data(model), geometry_data(geometry), q(model.nq) {
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"  // coal deprecates the flag for gjk_initial_guess (DefaultGuess here)
    for (auto& request : geometry_data.collisionRequests) request.enable_cached_gjk_guess = false;
#pragma GCC diagnostic pop
  }
  Data data;
  GeometryData geometry_data;
  Eigen::VectorXd q;
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
};

class Collider {
 public:
  Collider(const std::string& model_archive, const py::buffer& geometry_archive, int max_idle) : idle_(max_idle) {
    const py::buffer_info info = geometry_archive.request();
    if (info.ndim != 1 || info.itemsize != 1 || (info.size > 1 && info.strides[0] != 1))
      throw py::value_error("the geometry archive must be contiguous bytes");
    const char* bytes = static_cast<const char*>(info.ptr);
    const auto size = static_cast<std::size_t>(info.size);
    std::string problem;
    {
      py::gil_scoped_release release;  // a big mesh model takes a while to read (so101: 0.1 s)
      Model loaded;
      loaded.loadFromString(model_archive);
      model_ = loaded.cast<double>();  // rebuilds every joint, mimic joints whole (see the top of core.cpp)
      problem = model_problem(model_);
      if (problem.empty()) {
        boost::iostreams::stream_buffer<boost::iostreams::basic_array_source<char>> stream(bytes, size);
        boost::archive::binary_iarchive archive(stream);
        archive >> geometry_;
        problem = geometry_problem(model_, geometry_);
      }
    }
    if (!problem.empty()) throw py::value_error("the compiled collision checker cannot take this model: " + problem);
  }

  int nq() const { return model_.nq; }
  int njoints() const { return model_.njoints; }
  int ngeoms() const { return static_cast<int>(geometry_.ngeoms); }
  int npairs() const { return static_cast<int>(geometry_.collisionPairs.size()); }

  std::vector<std::pair<int, int>> pairs() const {
    std::vector<std::pair<int, int>> out;
    for (const auto& pair : geometry_.collisionPairs) out.emplace_back(static_cast<int>(pair.first), static_cast<int>(pair.second));
    return out;
  }

  std::vector<int> parent_joints() const {
    std::vector<int> out;
    for (const auto& object : geometry_.geometryObjects) out.push_back(static_cast<int>(object.parentJoint));
    return out;
  }

  // Self-collision at each configuration of Q (B, nq): ``in_collision`` (B,) whether any pair of ``active`` (P,) is
  // within ``margin`` (coal's security margin, m), and ``colliding`` (B, P) which. With ``first`` a configuration's
  // checks stop at its first active pair in collision, the only one marked. Inactive pairs are not checked (false).
  // The batch is shared between ``threads`` threads, ``chunk`` consecutive configurations at a time (0: kChunk, or
  // fewer so that each thread gets four chunks at least): small chunks, since one configuration's checks may cost
  // many times another's, and a thread that shares its core with other work ends later.
  void check(const Array& Q, const Bools& active, double margin, bool first, BoolOut& in_collision, BoolOut& colliding,
             int threads, py::ssize_t chunk) {
    if (Q.ndim() != 2 || Q.shape(1) != model_.nq) throw py::value_error("Q must have shape (B, " + std::to_string(model_.nq) + ")");
    const py::ssize_t B = Q.shape(0), P = npairs();
    check_shape(active, {P}, "active");
    if (!in_collision.writeable() || !colliding.writeable()) throw py::value_error("in_collision and colliding must be writeable");
    check_shape(in_collision, {B}, "in_collision");
    check_shape(colliding, {B, P}, "colliding");
    if (!std::isfinite(margin)) throw py::value_error("margin must be finite");
    if (chunk < 0) throw py::value_error("chunk must be at least 0");
    const std::vector<bool> on(active.data(), active.data() + P);
    const double* q = Q.data();
    bool* hit = in_collision.mutable_data();
    bool* flags = colliding.mutable_data();
    const int nq = model_.nq;
    run(B, threads, chunk, [&](Workspace& w) {
      GeometryData& gd = w.geometry_data;
      for (py::ssize_t k = 0; k < P; ++k) {
        gd.activeCollisionPairs[static_cast<size_t>(k)] = on[static_cast<size_t>(k)];
        gd.collisionRequests[static_cast<size_t>(k)].security_margin = margin;
      }
    }, [&](Workspace& w, py::ssize_t b) {
      w.q = Eigen::Map<const Eigen::VectorXd>(q + b * nq, nq);
      GeometryData& gd = w.geometry_data;
      const bool any = pinocchio::computeCollisions(model_, w.data, geometry_, gd, w.q, first);
      hit[b] = any;
      bool* row = flags + b * P;
      std::fill(row, row + P, false);
      if (any && first) {
        row[gd.collisionPairIndex] = true;  // where it stopped: the later pairs' results are the last call's
      } else if (any) {
        for (py::ssize_t k = 0; k < P; ++k)
          row[k] = on[static_cast<size_t>(k)] && gd.collisionResults[static_cast<size_t>(k)].isCollision();
      }
    });
  }

 private:
  // ``prepare(w)`` once per thread, then ``body(w, b)`` for every b in [0, B) on ``threads`` threads (the caller's
  // one of them), each with its own workspace, taking ``chunk`` consecutive b at a time; the GIL released
  // (kinserve::run_parts).
  template <typename Prepare, typename Body>
  void run(py::ssize_t B, int threads, py::ssize_t chunk, Prepare prepare, Body body) {
    if (B == 0) return;
    const int T = thread_count(B, threads);
    if (chunk == 0) chunk = std::clamp<py::ssize_t>(B / (4 * T), 1, kChunk);
    kinserve::run_parts(B, T, chunk, [&](auto each) {
      auto w = idle_.take([this] { return std::make_unique<Workspace>(model_, geometry_); });
      prepare(*w);
      each([&](py::ssize_t b) { body(*w, b); });
    });
  }

  Model model_;
  GeometryModel geometry_;
  kinserve::IdlePool<Workspace> idle_;
};

}  // namespace

void register_collider(py::module_& m) {
  m.attr("COAL_VERSION") = COAL_VERSION;  // coal's library carries no version in its SONAME either
  py::class_<Collider>(m, "Collider", "Self-collision checks over batches (pinocchio::computeCollisions per configuration), GIL released")
      .def(py::init<const std::string&, const py::buffer&, int>(), py::arg("model"), py::arg("geometry"), py::arg("max_idle") = 2,
           "A checker from ``model.saveToString()`` and the bytes of ``GeometryModel.saveToBinary(StreamBuffer)``, keeping at most "
           "``max_idle`` idle Data and GeometryData between calls")
      .def_property_readonly("nq", &Collider::nq)
      .def_property_readonly("njoints", &Collider::njoints)
      .def_property_readonly("ngeoms", &Collider::ngeoms)
      .def_property_readonly("npairs", &Collider::npairs)
      .def_property_readonly("pairs", &Collider::pairs)
      .def_property_readonly("parent_joints", &Collider::parent_joints)
      .def("check", &Collider::check, py::arg("Q"), py::arg("active"), py::arg("margin"), py::arg("first"),
           py::arg("in_collision").noconvert(), py::arg("colliding").noconvert(), py::arg("threads") = 1, py::arg("chunk") = 0);
}
