// kinserve's compiled batch core: forward kinematics and frame Jacobians over whole batches of
// configurations, in C++, with the GIL released and the batch split over threads.
//
// Built against the Pinocchio C++ library that the `pin` wheel ships (setup.py), with
// PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION: the algorithms called here are the library's own compiled
// instantiations, the very code the Python bindings call, so each configuration gives the numbers a
// Python loop over the same Pinocchio calls gives, bit for bit. Each configuration depends on its own q
// only, so the answer is the same whatever the number of threads.
//
// The model crosses over from Python as `model.saveToString()`. Pinocchio 4.1 restores a mimic joint
// from that archive without its extended sizes (nq/nvExtended = -1: a Data built from it crashes), so
// the loaded model is cast (`Model::cast`, which rebuilds each mimic joint from its parts) and checked
// joint by joint against the model's own size tables before anything is computed with it.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <exception>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/kinematics.hpp"
#include "pinocchio/multibody.hpp"
#include "pinocchio/serialization.hpp"

namespace py = pybind11;
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using Out = py::array_t<double, py::array::c_style>;  // written in place: never a converted copy

namespace {

constexpr int kMaxThreads = 64;

pinocchio::ReferenceFrame reference_of(const std::string& name) {
  if (name == "LOCAL_WORLD_ALIGNED") return pinocchio::LOCAL_WORLD_ALIGNED;
  if (name == "LOCAL") return pinocchio::LOCAL;
  if (name == "WORLD") return pinocchio::WORLD;
  throw py::value_error("reference must be LOCAL_WORLD_ALIGNED, LOCAL or WORLD; got '" + name + "'");
}

// Why ``model`` cannot be computed with (an empty string when it can): every joint's sizes and indices
// must agree with the model's tables, which the archive carries separately from the joints.
std::string model_problem(const Model& model) {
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

// A 4×4 homogeneous matrix, row-major, from a placement.
inline void write_pose(const pinocchio::SE3& X, double* out) {
  Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> target(out);
  target = X.toHomogeneousMatrix();
}

// A 6×n column-major Jacobian into a row-major (6, n) block.
inline void write_jacobian(const Data::Matrix6x& J, double* out) {
  Eigen::Map<Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>> target(out, 6, J.cols());
  target = J;
}

void check_out(const Out& out, std::initializer_list<py::ssize_t> shape, const char* name) {
  if (!out.writeable()) throw py::value_error(std::string(name) + " is not writeable");
  if (out.ndim() != static_cast<py::ssize_t>(shape.size()))
    throw py::value_error(std::string(name) + " has the wrong number of dimensions");
  py::ssize_t k = 0;
  for (py::ssize_t n : shape) {
    if (out.shape(k) != n) throw py::value_error(std::string(name) + " has the wrong shape");
    ++k;
  }
}

class Core {
 public:
  Core(const std::string& archive, int max_idle) : max_idle_(std::max(0, max_idle)) {
    Model loaded;
    loaded.loadFromString(archive);
    model_ = loaded.cast<double>();  // rebuilds every joint, mimic joints whole (see the top of this file)
    const std::string problem = model_problem(model_);
    if (!problem.empty()) throw py::value_error("the compiled core cannot take this model: " + problem);
  }

  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }
  int nv_extended() const { return model_.nvExtended; }
  int njoints() const { return model_.njoints; }
  int nframes() const { return model_.nframes; }

  // World poses (B, F, 4, 4) of ``frame_ids``: forwardKinematics, then updateFramePlacement per frame.
  void frame_poses(const Array& Q, const std::vector<long>& frame_ids, Out& out, int threads) {
    const py::ssize_t B = batch(Q);
    const py::ssize_t F = static_cast<py::ssize_t>(frame_ids.size());
    for (long f : frame_ids) check_frame(f);
    check_out(out, {B, F, 4, 4}, "out");
    const double* q = Q.data();
    double* o = out.mutable_data();
    const int nq = model_.nq;
    run(B, threads, [&](Data& data, Eigen::VectorXd& qb, Data::Matrix6x&, py::ssize_t b) {
      qb = Eigen::Map<const Eigen::VectorXd>(q + b * nq, nq);
      pinocchio::forwardKinematics(model_, data, qb);
      for (py::ssize_t k = 0; k < F; ++k) {
        const auto& X = pinocchio::updateFramePlacement(model_, data, static_cast<pinocchio::FrameIndex>(frame_ids[k]));
        write_pose(X, o + (b * F + k) * 16);
      }
    });
  }

  // J (B, 6, nv) of frame ``frame_id`` in ``reference`` by computeFrameJacobian, and with ``poses`` (B, 4, 4)
  // the frame's world pose at the same q (the one computeFrameJacobian placed, for LOCAL_WORLD_ALIGNED;
  // otherwise forwardKinematics and updateFramePlacement, since it places no frame for LOCAL or WORLD).
  void frame_jacobians(const Array& Q, long frame_id, const std::string& reference, Out& J, py::object poses, int threads) {
    const py::ssize_t B = batch(Q);
    check_frame(frame_id);
    const pinocchio::ReferenceFrame rf = reference_of(reference);
    check_out(J, {B, 6, model_.nv}, "J");
    double* X = nullptr;
    Out X_out;
    if (!poses.is_none()) {
      if (!Out::check_(poses)) throw py::type_error("poses must be a C-contiguous float64 array");
      X_out = py::reinterpret_borrow<Out>(poses);
      check_out(X_out, {B, 4, 4}, "poses");
      X = X_out.mutable_data();
    }
    const double* q = Q.data();
    double* j = J.mutable_data();
    const int nq = model_.nq, nv = model_.nv;
    const auto fid = static_cast<pinocchio::FrameIndex>(frame_id);
    run(B, threads, [&](Data& data, Eigen::VectorXd& qb, Data::Matrix6x& Jb, py::ssize_t b) {
      qb = Eigen::Map<const Eigen::VectorXd>(q + b * nq, nq);
      Jb.setZero();
      pinocchio::computeFrameJacobian(model_, data, qb, fid, rf, Jb);
      write_jacobian(Jb, j + b * 6 * nv);
      if (X != nullptr) {
        if (rf != pinocchio::LOCAL_WORLD_ALIGNED) {
          pinocchio::forwardKinematics(model_, data, qb);
          pinocchio::updateFramePlacement(model_, data, fid);
        }
        write_pose(data.oMf[fid], X + b * 16);
      }
    });
  }

  // The whole-model spatial Jacobian data.J (B, 6, nvExtended) from computeJointJacobians, and the world pose
  // (B, 4, 4) of joint ``joint_id`` from the same call (``oMi``).
  void joint_jacobians(const Array& Q, long joint_id, Out& J, Out& poses, int threads) {
    const py::ssize_t B = batch(Q);
    check_joint(joint_id);
    check_out(J, {B, 6, model_.nvExtended}, "J");
    check_out(poses, {B, 4, 4}, "poses");
    const double* q = Q.data();
    double* j = J.mutable_data();
    double* X = poses.mutable_data();
    const int nq = model_.nq, ne = model_.nvExtended;
    const auto jid = static_cast<pinocchio::JointIndex>(joint_id);
    run(B, threads, [&](Data& data, Eigen::VectorXd& qb, Data::Matrix6x&, py::ssize_t b) {
      qb = Eigen::Map<const Eigen::VectorXd>(q + b * nq, nq);
      pinocchio::computeJointJacobians(model_, data, qb);
      Eigen::Map<Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>>(j + b * 6 * ne, 6, ne) = data.J;
      write_pose(data.oMi[jid], X + b * 16);
    });
  }

  // After computeJointJacobians: J (B, 6, nv) of frame ``frame_id`` (getFrameJacobian of its parent joint and
  // placement, LOCAL_WORLD_ALIGNED), its world pose (B, 4, 4), and the world rotation (B, 3, 3) of frame
  // ``other_id``, all from the same call (every joint is placed).
  void placed_jacobians(const Array& Q, long frame_id, long other_id, Out& J, Out& poses, Out& rotations, int threads) {
    const py::ssize_t B = batch(Q);
    check_frame(frame_id);
    check_frame(other_id);
    const auto& F = model_.frames[static_cast<size_t>(frame_id)];
    const auto& A = model_.frames[static_cast<size_t>(other_id)];
    const pinocchio::JointIndex jF = F.parentJoint, jA = A.parentJoint;
    const pinocchio::SE3 XF = F.placement, XA = A.placement;
    check_out(J, {B, 6, model_.nv}, "J");
    check_out(poses, {B, 4, 4}, "poses");
    check_out(rotations, {B, 3, 3}, "rotations");
    const double* q = Q.data();
    double* j = J.mutable_data();
    double* X = poses.mutable_data();
    double* R = rotations.mutable_data();
    const int nq = model_.nq, nv = model_.nv;
    run(B, threads, [&](Data& data, Eigen::VectorXd& qb, Data::Matrix6x& Jb, py::ssize_t b) {
      qb = Eigen::Map<const Eigen::VectorXd>(q + b * nq, nq);
      pinocchio::computeJointJacobians(model_, data, qb);
      Jb.setZero();
      pinocchio::getFrameJacobian(model_, data, jF, XF, pinocchio::LOCAL_WORLD_ALIGNED, Jb);
      write_jacobian(Jb, j + b * 6 * nv);
      write_pose(data.oMi[jF] * XF, X + b * 16);
      Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(R + b * 9) = (data.oMi[jA] * XA).rotation();
    });
  }

 private:
  py::ssize_t batch(const Array& Q) const {
    if (Q.ndim() != 2 || Q.shape(1) != model_.nq)
      throw py::value_error("Q must have shape (B, " + std::to_string(model_.nq) + ")");
    return Q.shape(0);
  }
  void check_frame(long f) const {
    if (f < 0 || f >= model_.nframes) throw py::value_error("frame id " + std::to_string(f) + " is out of range");
  }
  void check_joint(long j) const {
    if (j < 0 || j >= model_.njoints) throw py::value_error("joint id " + std::to_string(j) + " is out of range");
  }

  std::unique_ptr<Data> take() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!idle_.empty()) {
        std::unique_ptr<Data> data = std::move(idle_.back());
        idle_.pop_back();
        return data;
      }
    }
    return std::make_unique<Data>(model_);
  }
  void give(std::unique_ptr<Data> data) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (static_cast<int>(idle_.size()) < max_idle_) idle_.push_back(std::move(data));
  }

  // ``body(data, q, J, b)`` for every b in [0, B): the batch cut into ``threads`` contiguous parts, one thread
  // and one Data each (the caller's thread takes the first part), the GIL released throughout.
  template <typename Body>
  void run(py::ssize_t B, int threads, Body body) {
    if (B == 0) return;
    const int T = static_cast<int>(std::min<py::ssize_t>(std::clamp(threads, 1, kMaxThreads), B));
    py::gil_scoped_release release;
    std::vector<std::exception_ptr> errors(static_cast<size_t>(T));
    auto part = [&](int k) {
      std::unique_ptr<Data> data;
      try {
        data = take();
        Eigen::VectorXd q(model_.nq);
        Data::Matrix6x J(6, model_.nv);
        const py::ssize_t lo = B * k / T, hi = B * (k + 1) / T;
        for (py::ssize_t b = lo; b < hi; ++b) body(*data, q, J, b);
      } catch (...) {
        errors[static_cast<size_t>(k)] = std::current_exception();
      }
      if (data) give(std::move(data));
    };
    std::vector<std::thread> pool;
    pool.reserve(static_cast<size_t>(T - 1));
    try {
      for (int k = 1; k < T; ++k) pool.emplace_back(part, k);
    } catch (...) {
      for (auto& t : pool) t.join();
      throw;
    }
    part(0);
    for (auto& t : pool) t.join();
    for (auto& e : errors)
      if (e) std::rethrow_exception(e);
  }

  Model model_;
  std::mutex mutex_;
  std::vector<std::unique_ptr<Data>> idle_;
  int max_idle_;
};

}  // namespace

PYBIND11_MODULE(_core, m) {
  m.doc() = "kinserve's compiled batch core: Pinocchio forward kinematics and frame Jacobians over batches, GIL released";
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  m.attr("MAX_THREADS") = kMaxThreads;
  py::class_<Core>(m, "Core")
      .def(py::init<const std::string&, int>(), py::arg("archive"), py::arg("max_idle") = 2,
           "A core from ``model.saveToString()``, keeping at most ``max_idle`` idle pinocchio::Data between calls")
      .def_property_readonly("nq", &Core::nq)
      .def_property_readonly("nv", &Core::nv)
      .def_property_readonly("nv_extended", &Core::nv_extended)
      .def_property_readonly("njoints", &Core::njoints)
      .def_property_readonly("nframes", &Core::nframes)
      .def("frame_poses", &Core::frame_poses, py::arg("Q"), py::arg("frame_ids"), py::arg("out").noconvert(),
           py::arg("threads") = 1)
      .def("frame_jacobians", &Core::frame_jacobians, py::arg("Q"), py::arg("frame_id"), py::arg("reference"), py::arg("J").noconvert(),
           py::arg("poses") = py::none(), py::arg("threads") = 1)
      .def("joint_jacobians", &Core::joint_jacobians, py::arg("Q"), py::arg("joint_id"), py::arg("J").noconvert(), py::arg("poses").noconvert(),
           py::arg("threads") = 1)
      .def("placed_jacobians", &Core::placed_jacobians, py::arg("Q"), py::arg("frame_id"), py::arg("other_id"),
           py::arg("J").noconvert(), py::arg("poses").noconvert(), py::arg("rotations").noconvert(), py::arg("threads") = 1);
}
