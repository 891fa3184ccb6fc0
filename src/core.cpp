// kinserve's compiled batch core: forward kinematics, frame Jacobians and rigid-body dynamics (RNEA, CRBA,
// ABA, the Coriolis matrix, gravity torques) over whole batches of configurations, and the iterations of
// inverse kinematics over whole batches of targets, in C++, with the GIL released and the batch split over
// threads.
//
// Built against the Pinocchio C++ library that the `pin` wheel ships (setup.py), with
// PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION: the algorithms called here are the library's own compiled
// instantiations, the very code the Python bindings call, so each configuration gives the numbers a
// Python loop over the same Pinocchio calls gives, bit for bit. Each configuration (each IK target) depends
// on its own inputs only, so the answer is the same whatever the number of threads.
//
// The model crosses over from Python as `model.saveToString()`. Pinocchio 4.1 restores a mimic joint
// from that archive without its extended sizes (nq/nvExtended = -1: a Data built from it crashes), so
// the loaded model is cast (`Model::cast`, which rebuilds each mimic joint from its parts) and checked
// joint by joint against the model's own size tables before anything is computed with it.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <exception>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "pinocchio/algorithm/aba.hpp"
#include "pinocchio/algorithm/crba.hpp"
#include "checks.hpp"
#include "threads.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/kinematics.hpp"
#include "pinocchio/algorithm/rnea.hpp"
#include "pinocchio/math.hpp"
#include "pinocchio/multibody.hpp"
#include "pinocchio/spatial.hpp"
#include "pinocchio/serialization.hpp"

#include "collide.hpp"

namespace py = pybind11;
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using Out = py::array_t<double, py::array::c_style>;  // written in place: never a converted copy
using Int64s = py::array_t<int64_t, py::array::c_style | py::array::forcecast>;
using Int64Out = py::array_t<int64_t, py::array::c_style>;
using BoolOut = py::array_t<bool, py::array::c_style>;
using Vector6 = Eigen::Matrix<double, 6, 1>;
using RowMajor3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using RowMajor4 = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;
using RowMajorX = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// crba and aba are called with the argument type of the library's compiled instantiations (rnea and the others
// pass their arguments on as this type themselves)
using Ref = Eigen::Ref<const Eigen::VectorXd>;
using Gravity = std::optional<Eigen::Vector3d>;  // the world's gravity for one call (m/s²), else the model's
using Rows = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1>;  // at most the pose error's 6 rows
using RowsSquare = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;

namespace {

using kinserve::check_shape;
using kinserve::kMaxThreads;
using kinserve::model_problem;
using kinserve::thread_count;

pinocchio::ReferenceFrame reference_of(const std::string& name) {
  if (name == "LOCAL_WORLD_ALIGNED") return pinocchio::LOCAL_WORLD_ALIGNED;
  if (name == "LOCAL") return pinocchio::LOCAL;
  if (name == "WORLD") return pinocchio::WORLD;
  throw py::value_error("reference must be LOCAL_WORLD_ALIGNED, LOCAL or WORLD; got '" + name + "'");
}


// A 4×4 homogeneous matrix, row-major, from a placement.
inline void write_pose(const pinocchio::SE3& X, double* out) {
  Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> target(out);
  target = X.toHomogeneousMatrix();
}

// An n×n column-major matrix into a row-major (n, n) block.
inline void write_square(const Eigen::MatrixXd& M, double* out) {
  Eigen::Map<RowMajorX>(out, M.rows(), M.cols()) = M;
}

// A 6×n column-major Jacobian into a row-major (6, n) block.
inline void write_jacobian(const Data::Matrix6x& J, double* out) {
  Eigen::Map<Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>> target(out, 6, J.cols());
  target = J;
}


void check_out(const py::array& out, std::initializer_list<py::ssize_t> shape, const char* name) {
  if (!out.writeable()) throw py::value_error(std::string(name) + " is not writeable");
  check_shape(out, shape, name);
}

// ----------------------------------------------------------------------------- inverse kinematics
// The iterations of app/kinematics/ik.py's ``solve`` (its docstring states the method), one target at a time:
// the same attempts from the same starts, the same damped least-squares steps, joint-limit handling and stopping
// tests, and the same restart schedule. Python computes the starts that need its tables (the seed, the seed
// table's nearest entries) and everything after the iterations (the errors' norms, the reasons of failures).

// What an IK batch solves for, and the method's constants (all set from app/kinematics/ik.py).
struct IKOptions {
  long frame_id = 0;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // the point frame's origin in the frame's coordinates (m)
  std::vector<long> coordinate;                     // per degree of freedom: its index in Pinocchio's q
  std::vector<bool> circular;                       // per DoF: held as (cos θ, sin θ) at coordinate, coordinate + 1
  Eigen::VectorXd lower, upper;                     // per DoF, rad or m (±inf: unbounded)
  std::vector<bool> angular, full_turn;             // revolute or continuous; with a range of at least a turn
  std::vector<bool> axes = std::vector<bool>(6, true);  // the pose error's rows solved for: x, y, z, rx, ry, rz
  double position_tolerance = 1e-6, orientation_tolerance = 1e-6;  // m, rad
  int max_iterations = 30;
  bool joint_limits = true;
  uint64_t random_seed = 0;
  double damping = 0, lambda_min = 0, progress = 0, max_step = 0, at_limit = 0;
  int stall = 0, nearest = 0, fanout = 1;
};

// ik.uniforms: a number uniform in [0, 1), a pure function of (seed, target, attempt, joint) (SplitMix64's
// finaliser, two rounds, over the four combined; unsigned arithmetic wraps as numpy's uint64 does).
inline double uniform(uint64_t seed, uint64_t target, uint64_t attempt, uint64_t joint) {
  constexpr uint64_t golden = 0x9E3779B97F4A7C15ULL, m1 = 0xBF58476D1CE4E5B9ULL, m2 = 0x94D049BB133111EBULL;
  uint64_t x = seed * m1 + target * golden + attempt * m2 + (joint + 1) * (golden * m1);
  for (int round = 0; round < 2; ++round) {
    x = (x ^ (x >> 30)) * m1;
    x = (x ^ (x >> 27)) * m2;
    x ^= x >> 31;
  }
  return static_cast<double>(x >> 11) * 0x1.0p-53;
}

// The arrays of an IK batch, C-contiguous, batch axis first. The best-so-far arrays are read and written: a call
// goes on from where an earlier call for the same targets stopped (attempts > 0).
struct IKBatch {
  const double* targets;   // (B, 4, 4) world poses of the point frame (m)
  const double* starts;    // (B, 1 + nearest, n) joint values where attempt 1 starts, then attempts 2 … nearest + 1
  const double* ranges;    // (B, 2, n) later attempts start uniformly within [lo, hi) per joint
  const int64_t* numbers;  // (B,) each target's number in the whole request (what its draws derive from)
  double* q;               // (B, n) best joint values (rad or m)
  double* p;               // (B, 3) the point frame's world position there (m)
  double* R;               // (B, 3, 3) its world axes there
  double* e;               // (B, 6) the pose error there (m, rad; world axes)
  double* score;           // (B,) the squared norm of its selected rows
  bool* success;           // (B,)
  int64_t* counts;         // (B, 3) steps of all attempts, attempts started, attempts that stalled
};

// One attempt in progress: its joint values and what the last evaluation found there.
struct Lane {
  Lane(int n, int k) : x(n), A(k, n), e_sel(k) {}
  Eigen::VectorXd x;      // joint values (rad or m)
  Eigen::MatrixXd A;      // the task Jacobian's selected rows at x
  Rows e_sel;             // the pose error's selected rows at x
  Vector6 e;
  Eigen::Vector3d p;
  Eigen::Matrix3d R;
  double score = 0.0, best = 0.0;  // ‖e_sel‖², and the last one that gained PROGRESS on the one before
  int steps = 0, since = 0;  // steps taken; evaluations since the last gain
  bool done = false;         // within both tolerances (and the limits)
};

// One thread's solver: targets one after another, each with its attempts in lanes (ik.py's batch loop for one
// target). Joint values are the API's (one per DoF); Pinocchio's q is made from them at each evaluation.
class IKSolver {
 public:
  IKSolver(const Model& model, const IKOptions& o, const IKBatch& batch, int restarts)
      : model_(model), o_(o), batch_(batch), restarts_(restarts), n_(model.nv), fid_(static_cast<pinocchio::FrameIndex>(o.frame_id)),
        rows_(selected_rows(o.axes)), k_(static_cast<int>(rows_.size())), angular_rows_(rows_.back() >= 3),
        has_point_(!o.point.isZero(0.0)), joint_(model.frames[fid_].parentJoint),
        X_JP_(model.frames[fid_].placement * pinocchio::SE3(Eigen::Matrix3d::Identity(), o.point)),
        serial_(model.supports[joint_].size() == static_cast<size_t>(model.njoints) && model.nvExtended == model.nv && model.nv > 1),
        q_(Eigen::VectorXd::Zero(model.nq)), J_(6, model.nv), dq_(model.nv), y_(k_),
        held_(k_, n_), blocked_(static_cast<size_t>(n_)) {
    lanes_.reserve(static_cast<size_t>(std::max(o.nearest, o.fanout)));
  }

  // Target b from where its state says: its first attempt (at its seed) when none was made, else its restarts.
  void solve(Data& data, py::ssize_t b) {
    int64_t* count = batch_.counts + 3 * b;
    int64_t &iterations = count[0], &attempts = count[1], &stalls = count[2];
    bool& success = batch_.success[b];
    const Eigen::Map<const RowMajor4> target(batch_.targets + 16 * b);
    running_ = 0;
    if (attempts == 0)
      start(b, ++attempts);
    else if (!success)
      spawn(b, attempts);
    while (running_ > 0) {
      for (size_t i = 0; i < running_; ++i) evaluate(data, lanes_[i], target);
      // the best of this iteration: the earliest converged attempt, else the lowest error (the earliest on ties)
      size_t pick = 0;
      while (pick < running_ && !lanes_[pick].done) ++pick;
      if (pick == running_) {
        pick = 0;
        for (size_t i = 1; i < running_; ++i)
          if (lanes_[i].score < lanes_[pick].score) pick = i;
      }
      const Lane& chosen = lanes_[pick];
      if (chosen.done || chosen.score < batch_.score[b] || iterations == 0) record(b, chosen);
      success = chosen.done;
      for (size_t i = 0; i < running_; ++i) {
        Lane& lane = lanes_[i];
        const bool gained = lane.score < lane.best * (1.0 - o_.progress);
        lane.best = gained ? lane.score : lane.best;
        lane.since = gained ? 0 : lane.since + 1;
      }
      if (success) break;
      size_t kept = 0;
      bool ended = false;
      for (size_t i = 0; i < running_; ++i) {  // end the attempts that stalled or ran out of steps; step the others
        Lane& lane = lanes_[i];
        const bool stalled = lane.since >= o_.stall;
        if (stalled || lane.steps >= o_.max_iterations) {
          stalls += stalled;
          ended = true;
          continue;
        }
        step(lane);
        ++lane.steps;
        ++iterations;
        if (kept != i) std::swap(lanes_[kept], lane);  // the lanes stay in attempt order
        ++kept;
      }
      running_ = kept;
      if (ended) spawn(b, attempts);
    }
  }

 private:
  // After an attempt ended: its NEAREST table starts at once, then as many running as the target has made (at most
  // FANOUT), within its restarts.
  void spawn(py::ssize_t b, int64_t& attempts) {
    const int64_t room = restarts_ + 1 - attempts;
    const int64_t wanted = attempts <= o_.nearest ? o_.nearest : std::min<int64_t>(attempts, o_.fanout);
    const int64_t count = std::max<int64_t>(std::min<int64_t>(wanted - static_cast<int64_t>(running_), room), 0);
    for (int64_t k = 0; k < count; ++k) start(b, ++attempts);
  }

  // A lane for attempt ``attempt`` of target b: the given starts for the first 1 + NEAREST, then seeded draws.
  void start(py::ssize_t b, int64_t attempt) {
    if (running_ == lanes_.size()) lanes_.emplace_back(n_, k_);
    Lane& lane = lanes_[running_++];
    lane.steps = lane.since = 0;
    lane.best = std::numeric_limits<double>::infinity();
    if (attempt - 1 <= o_.nearest) {
      lane.x = Eigen::Map<const Eigen::VectorXd>(batch_.starts + (b * (1 + o_.nearest) + attempt - 1) * n_, n_);
    } else {
      const double* lo = batch_.ranges + b * 2 * n_;
      const double* hi = lo + n_;
      const auto number = static_cast<uint64_t>(batch_.numbers[b]);
      for (int j = 0; j < n_; ++j)
        lane.x[j] = lo[j] + (hi[j] - lo[j]) * uniform(o_.random_seed, number, static_cast<uint64_t>(attempt), static_cast<uint64_t>(j));
    }
  }

  // The point frame's pose, the pose error e = [p_T − p; log3(R_T·Rᵀ)] (world axes), its selected rows and their
  // squared norm, convergence, and the task Jacobian's selected rows A = [J_v; Jlog3·J_ω] at the lane's joint values.
  void evaluate(Data& data, Lane& lane, const Eigen::Map<const RowMajor4>& target) {
    for (int k = 0; k < n_; ++k) {
      const auto c = static_cast<Eigen::Index>(o_.coordinate[static_cast<size_t>(k)]);
      if (o_.circular[static_cast<size_t>(k)]) {
        q_[c] = std::cos(lane.x[k]);
        q_[c + 1] = std::sin(lane.x[k]);
      } else {
        q_[c] = lane.x[k];
      }
    }
    if (serial_) {  // every joint moves the frame: the whole-model spatial Jacobian is its own (as PointFrame.serial)
      pinocchio::computeJointJacobians(model_, data, q_);
      const pinocchio::SE3 X = data.oMi[joint_] * X_JP_;
      lane.R = X.rotation();
      lane.p = X.translation();
      J_ = data.J;
      J_.topRows<3>() -= pinocchio::skew(lane.p) * J_.bottomRows<3>();  // at the world origin → at P: v_P = v_O + ω × p
    } else {
      J_.setZero();
      pinocchio::computeFrameJacobian(model_, data, q_, fid_, pinocchio::LOCAL_WORLD_ALIGNED, J_);
      const pinocchio::SE3& X = data.oMf[fid_];
      lane.R = X.rotation();
      lane.p = X.translation();
      if (has_point_) {  // v_P = v_F + ω × r
        const Eigen::Vector3d r = lane.R * o_.point;
        lane.p += r;
        J_.topRows<3>() -= pinocchio::skew(r) * J_.bottomRows<3>();
      }
    }
    const Eigen::Matrix3d E = target.topLeftCorner<3, 3>() * lane.R.transpose();
    double theta = 0.0;
    lane.e.head<3>() = target.topRightCorner<3, 1>() - lane.p;
    lane.e.tail<3>() = pinocchio::log3(E, theta);
    double squares[2] = {0.0, 0.0};  // ‖selected linear rows‖², ‖selected angular rows‖²
    for (int r = 0; r < 6; ++r) squares[r / 3] += o_.axes[static_cast<size_t>(r)] ? lane.e[r] * lane.e[r] : 0.0;
    for (size_t i = 0; i < rows_.size(); ++i) lane.e_sel[static_cast<Eigen::Index>(i)] = lane.e[rows_[i]];
    lane.score = lane.e_sel.squaredNorm();
    lane.done = std::sqrt(squares[0]) <= o_.position_tolerance && std::sqrt(squares[1]) <= o_.orientation_tolerance &&
                (!o_.joint_limits || within(lane.x));
    if (angular_rows_) {
      pinocchio::Jlog3(theta, lane.e.tail<3>(), Jlog_);
      Jw_.noalias() = Jlog_ * J_.bottomRows<3>();
    }
    for (size_t i = 0; i < rows_.size(); ++i) {
      if (rows_[i] < 3)
        lane.A.row(static_cast<Eigen::Index>(i)) = J_.row(rows_[i]);
      else
        lane.A.row(static_cast<Eigen::Index>(i)) = Jw_.row(rows_[i] - 3);
    }
  }

  // One damped least-squares step; with joint limits, a joint at a limit that the step pushes outwards is held
  // (its column zeroed, the step solved again), then the joint values are projected onto the limits.
  void step(Lane& lane) {
    dls(lane.A, lane.e_sel);
    if (o_.joint_limits) {
      bool any = false;
      for (int j = 0; j < n_; ++j) {
        const auto k = static_cast<size_t>(j);
        const double x = lane.x[j];
        blocked_[k] = !o_.full_turn[k] &&
                      ((x <= o_.lower[j] + o_.at_limit && dq_[j] < 0) || (x >= o_.upper[j] - o_.at_limit && dq_[j] > 0));
        any = any || blocked_[k];
      }
      if (any) {
        held_ = lane.A;
        for (int j = 0; j < n_; ++j)
          if (blocked_[static_cast<size_t>(j)]) held_.col(j).setZero();
        dls(held_, lane.e_sel);
      }
    }
    lane.x += dq_;
    if (o_.joint_limits) project(lane.x);
  }

  // dq = Aᵀ·(A·Aᵀ + λI)⁻¹·e with λ = DAMPING·‖e‖² + LAMBDA_MIN, scaled to at most MAX_STEP per joint.
  void dls(const Eigen::MatrixXd& A, const Rows& e) {
    if (k_ == 6)  // the whole pose: a fixed-size system (unrolled)
      dls_in<Eigen::Matrix<double, 6, 6>>(A, e);
    else
      dls_in<RowsSquare>(A, e);
    const double biggest = dq_.cwiseAbs().maxCoeff();
    if (biggest > o_.max_step) dq_ *= o_.max_step / biggest;
  }

  template <typename Square>
  void dls_in(const Eigen::MatrixXd& A, const Rows& e) {
    Square M(k_, k_);
    M.noalias() = A * A.transpose();
    M.diagonal().array() += o_.damping * e.squaredNorm() + o_.lambda_min;
    const Eigen::LLT<Square> llt(M);
    if (llt.info() == Eigen::Success)
      y_ = llt.solve(e);
    else
      y_ = M.partialPivLu().solve(e);
    dq_.noalias() = A.transpose() * y_;
  }

  // Limits.project: a joint outside its limits moves by whole turns when that lands inside (angles), else is clamped.
  void project(Eigen::VectorXd& x) const {
    constexpr double two_pi = 2.0 * M_PI;
    for (int j = 0; j < n_; ++j) {
      const double v = x[j], lo = o_.lower[j], hi = o_.upper[j];
      if (!(v < lo || v > hi)) continue;
      const double turned = v + two_pi * (v < lo ? std::ceil((lo - v) / two_pi) : -std::ceil((v - hi) / two_pi));
      const bool ok = o_.angular[static_cast<size_t>(j)] && std::isfinite(turned) && turned >= lo && turned <= hi;
      x[j] = ok ? turned : std::min(std::max(v, lo), hi);
    }
  }

  bool within(const Eigen::VectorXd& x) const {
    return ((x.array() >= o_.lower.array()) && (x.array() <= o_.upper.array())).all();
  }

  void record(py::ssize_t b, const Lane& lane) {
    Eigen::Map<Eigen::VectorXd>(batch_.q + b * n_, n_) = lane.x;
    Eigen::Map<Eigen::Vector3d>(batch_.p + 3 * b) = lane.p;
    Eigen::Map<RowMajor3>(batch_.R + 9 * b) = lane.R;
    Eigen::Map<Vector6>(batch_.e + 6 * b) = lane.e;
    batch_.score[b] = lane.score;
  }

  static std::vector<int> selected_rows(const std::vector<bool>& axes) {
    std::vector<int> rows;
    for (int r = 0; r < 6; ++r)
      if (axes[static_cast<size_t>(r)]) rows.push_back(r);
    return rows;
  }

  const Model& model_;
  const IKOptions& o_;
  const IKBatch& batch_;
  const int restarts_, n_;
  const pinocchio::FrameIndex fid_;
  const std::vector<int> rows_;  // the pose error's rows solved for
  const int k_;
  const bool angular_rows_, has_point_;
  const pinocchio::JointIndex joint_;  // the frame's parent joint
  const pinocchio::SE3 X_JP_;          // the point frame's placement in it
  const bool serial_;
  std::vector<Lane> lanes_;  // the first running_ are the target's attempts in progress, in attempt order
  size_t running_ = 0;
  Eigen::VectorXd q_;  // Pinocchio's configuration
  Data::Matrix6x J_;
  Eigen::Matrix3d Jlog_;
  Eigen::Matrix<double, 3, Eigen::Dynamic> Jw_;
  Eigen::VectorXd dq_;
  Rows y_;
  Eigen::MatrixXd held_;
  std::vector<bool> blocked_;
};

// Why ``o`` cannot be solved for with ``model`` (an empty string when it can).
std::string options_problem(const Model& model, const IKOptions& o) {
  const auto n = static_cast<size_t>(model.nv);
  if (n == 0) return "the model has no degree of freedom";
  if (o.frame_id < 0 || o.frame_id >= model.nframes) return "frame id " + std::to_string(o.frame_id) + " is out of range";
  if (o.coordinate.size() != n || o.circular.size() != n || o.angular.size() != n || o.full_turn.size() != n ||
      static_cast<size_t>(o.lower.size()) != n || static_cast<size_t>(o.upper.size()) != n)
    return "coordinate, circular, lower, upper, angular and full_turn need one entry per degree of freedom (" + std::to_string(n) + ")";
  for (size_t k = 0; k < n; ++k)
    if (o.coordinate[k] < 0 || o.coordinate[k] + (o.circular[k] ? 1 : 0) >= model.nq) return "a coordinate is out of range";
  if (o.axes.size() != 6 || std::none_of(o.axes.begin(), o.axes.end(), [](bool a) { return a; }))
    return "axes needs 6 entries, at least one true";
  if (o.nearest < 0 || o.fanout < 1 || o.stall < 1 || o.max_iterations < 0) return "nearest, fanout, stall or max_iterations is out of range";
  return "";
}

class Core {
 public:
  Core(const std::string& archive, int max_idle) : idle_(max_idle) {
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

  // IK of the targets ``which`` (indices into the batch), each from where its state stands (ik.py's solve, see
  // IKSolver): attempts 1 … 1 + ``restarts`` at most, the GIL released, the targets shared between the threads.
  void ik(const IKOptions& o, const Array& targets, const Array& starts, const Array& ranges, const Int64s& numbers,
          const Int64s& which, int restarts, Out& q, Out& p, Out& R, Out& e, Out& score, BoolOut& success, Int64Out& counts,
          int threads) {
    const std::string problem = options_problem(model_, o);
    if (!problem.empty()) throw py::value_error("IK options: " + problem);
    if (targets.ndim() != 3) throw py::value_error("targets must have shape (B, 4, 4)");
    const py::ssize_t B = targets.shape(0), n = model_.nv;
    check_shape(targets, {B, 4, 4}, "targets");
    check_shape(starts, {B, 1 + o.nearest, n}, "starts");
    check_shape(ranges, {B, 2, n}, "ranges");
    check_shape(numbers, {B}, "numbers");
    check_out(q, {B, n}, "q");
    check_out(p, {B, 3}, "p");
    check_out(R, {B, 3, 3}, "R");
    check_out(e, {B, 6}, "e");
    check_out(score, {B}, "score");
    check_out(success, {B}, "success");
    check_out(counts, {B, 3}, "counts");
    if (which.ndim() != 1) throw py::value_error("which must be one-dimensional");
    const int64_t* w = which.data();
    std::vector<bool> seen(static_cast<size_t>(B), false);
    for (py::ssize_t i = 0; i < which.shape(0); ++i) {
      if (w[i] < 0 || w[i] >= B || seen[static_cast<size_t>(w[i])]) throw py::value_error("which must hold distinct targets of the batch");
      seen[static_cast<size_t>(w[i])] = true;
    }
    if (restarts < 0) throw py::value_error("restarts must be at least 0");
    const IKBatch batch{targets.data(), starts.data(), ranges.data(), numbers.data(), q.mutable_data(), p.mutable_data(),
                        R.mutable_data(), e.mutable_data(), score.mutable_data(), success.mutable_data(), counts.mutable_data()};
    run_with(
        which.shape(0), threads, 1, [&] { return IKSolver(model_, o, batch, restarts); },
        [&](Data& data, IKSolver& solver, py::ssize_t i) { solver.solve(data, w[i]); });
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

  // A frame every joint moves (a serial chain to it): J (B, 6, nv) at the frame's origin in world axes
  // (LOCAL_WORLD_ALIGNED) and its world pose (B, 4, 4), from computeJointJacobians: data.J (the spatial Jacobian,
  // the frame's own) and oMi[joint_id] composed with ``placement`` (4, 4), then the linear rows shifted to the
  // frame's origin p, v = v_O − p × ω. Each product and sum in the order of jacobians.py's numpy path
  // (compose, cross_columns), with no fused multiply-adds (-ffp-contract=off): the same bits.
  void chain_jacobians(const Array& Q, long joint_id, const Array& placement, Out& J, Out& poses, int threads) {
    const py::ssize_t B = batch(Q);
    check_joint(joint_id);
    check_shape(placement, {4, 4}, "placement");
    check_out(J, {B, 6, model_.nv}, "J");
    check_out(poses, {B, 4, 4}, "poses");
    if (model_.nvExtended != model_.nv) throw py::value_error("chain_jacobians: a model with mimic joints");
    RowMajor4 Y = Eigen::Map<const RowMajor4>(placement.data());
    const double* q = Q.data();
    double* j = J.mutable_data();
    double* X = poses.mutable_data();
    const int nq = model_.nq, nv = model_.nv;
    const auto jid = static_cast<pinocchio::JointIndex>(joint_id);
    run(B, threads, [&](Data& data, Eigen::VectorXd& qb, Data::Matrix6x&, py::ssize_t b) {
      qb = Eigen::Map<const Eigen::VectorXd>(q + b * nq, nq);
      pinocchio::computeJointJacobians(model_, data, qb);
      const RowMajor4 W = data.oMi[jid].toHomogeneousMatrix();
      double* x = X + b * 16;
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) {
          double sum = W(r, 0) * Y(0, c);
          sum = sum + W(r, 1) * Y(1, c);
          sum = sum + W(r, 2) * Y(2, c);
          x[r * 4 + c] = sum + W(r, 3) * Y(3, c);
        }
      const double p0 = x[3], p1 = x[7], p2 = x[11];
      double* out = j + b * 6 * nv;
      for (int c = 0; c < nv; ++c) {
        const double v0 = data.J(0, c), v1 = data.J(1, c), v2 = data.J(2, c);
        const double w0 = data.J(3, c), w1 = data.J(4, c), w2 = data.J(5, c);
        out[0 * nv + c] = v0 - (p1 * w2 - p2 * w1);
        out[1 * nv + c] = v1 - (p2 * w0 - p0 * w2);
        out[2 * nv + c] = v2 - (p0 * w1 - p1 * w0);
        out[3 * nv + c] = w0;
        out[4 * nv + c] = w1;
        out[5 * nv + c] = w2;
      }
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

  // ------------------------------------------------------------------------- dynamics
  // The Pinocchio calls of app/kinematics/dynamics.py for models without a payload, one configuration at a time,
  // each written straight into its row of the outputs. ``gravity`` (m/s², world axes): the call computes with a
  // copy of the model whose gravity is (gravity, 0), as dynamics.with_gravity's; none: the model's own. CRBA, ABA
  // and the Coriolis matrix are refused for models with mimic joints, where the numpy path does not call them
  // (Pinocchio 4.1's are wrong or refused there); RNEA and the gravity torques take them, as the numpy path does.

  // τ (B, nv) = rnea(q, v, a).
  void inverse_dynamics(const Array& Q, const Array& V, const Array& A, Out& tau, const Gravity& gravity, int threads) {
    const py::ssize_t B = batch(Q);
    const py::ssize_t nv = model_.nv;
    check_shape(V, {B, nv}, "V");
    check_shape(A, {B, nv}, "A");
    check_out(tau, {B, nv}, "tau");
    std::unique_ptr<Model> copy;
    const Model& model = weighed(gravity, copy);
    const double *q = Q.data(), *v = V.data(), *a = A.data();
    double* t = tau.mutable_data();
    run_states(B, threads, [&](Data& data, State& s, py::ssize_t b) {
      s.load(q, v, a, b);
      Eigen::Map<Eigen::VectorXd>(t + b * nv, nv) = pinocchio::rnea(model, data, s.q, s.v, s.a);
    });
  }

  // g(q) (B, nv) = computeGeneralizedGravity(q).
  void gravity_torques(const Array& Q, Out& g, const Gravity& gravity, int threads) {
    const py::ssize_t B = batch(Q);
    const py::ssize_t nv = model_.nv;
    check_out(g, {B, nv}, "g");
    std::unique_ptr<Model> copy;
    const Model& model = weighed(gravity, copy);
    const double* q = Q.data();
    double* o = g.mutable_data();
    run_states(B, threads, [&](Data& data, State& s, py::ssize_t b) {
      s.load(q, nullptr, nullptr, b);
      Eigen::Map<Eigen::VectorXd>(o + b * nv, nv) = pinocchio::computeGeneralizedGravity(model, data, s.q);
    });
  }

  // M (B, nv, nv), whole and symmetric, as Pinocchio's Python ``crba`` answers it: M zeroed, crba (LOCAL), then
  // its upper triangle mirrored (make_symmetric).
  void mass_matrices(const Array& Q, Out& M, int threads) {
    const py::ssize_t B = batch(Q);
    const py::ssize_t nv = model_.nv;
    no_mimic("mass_matrices");
    check_out(M, {B, nv, nv}, "M");
    const double* q = Q.data();
    double* o = M.mutable_data();
    run_states(B, threads, [&](Data& data, State& s, py::ssize_t b) {
      s.load(q, nullptr, nullptr, b);
      write_square(mass_matrix(model_, data, s.q), o + b * nv * nv);
    });
  }

  // q̈ (B, nv) = aba(q, v, τ) (LOCAL convention, the Python binding's default).
  void forward_dynamics(const Array& Q, const Array& V, const Array& TAU, Out& qddot, const Gravity& gravity, int threads) {
    const py::ssize_t B = batch(Q);
    const py::ssize_t nv = model_.nv;
    no_mimic("forward_dynamics");
    check_shape(V, {B, nv}, "V");
    check_shape(TAU, {B, nv}, "tau");
    check_out(qddot, {B, nv}, "qddot");
    std::unique_ptr<Model> copy;
    const Model& model = weighed(gravity, copy);
    const double *q = Q.data(), *v = V.data(), *t = TAU.data();
    double* o = qddot.mutable_data();
    run_states(B, threads, [&](Data& data, State& s, py::ssize_t b) {
      s.load(q, v, t, b);
      Eigen::Map<Eigen::VectorXd>(o + b * nv, nv) = pinocchio::aba(model, data, Ref(s.q), Ref(s.v), Ref(s.a), pinocchio::Convention::LOCAL);
    });
  }

  // At every (q, v), in this order with one Data, as queries.dynamics_terms: M (B, nv, nv) as mass_matrices,
  // C (B, nv, nv) = computeCoriolisMatrix(q, v), g (B, nv) = computeGeneralizedGravity(q) and
  // nle (B, nv) = rnea(q, v, 0).
  void dynamics_terms(const Array& Q, const Array& V, Out& M, Out& C, Out& g, Out& nle, const Gravity& gravity, int threads) {
    const py::ssize_t B = batch(Q);
    const py::ssize_t nv = model_.nv;
    no_mimic("dynamics_terms");
    check_shape(V, {B, nv}, "V");
    check_out(M, {B, nv, nv}, "M");
    check_out(C, {B, nv, nv}, "C");
    check_out(g, {B, nv}, "g");
    check_out(nle, {B, nv}, "nle");
    std::unique_ptr<Model> copy;
    const Model& model = weighed(gravity, copy);
    const double *q = Q.data(), *v = V.data();
    double *oM = M.mutable_data(), *oC = C.mutable_data(), *og = g.mutable_data(), *on = nle.mutable_data();
    run_states(B, threads, [&](Data& data, State& s, py::ssize_t b) {
      s.load(q, v, nullptr, b);
      s.a.setZero();
      write_square(mass_matrix(model, data, s.q), oM + b * nv * nv);
      write_square(pinocchio::computeCoriolisMatrix(model, data, s.q, s.v), oC + b * nv * nv);
      Eigen::Map<Eigen::VectorXd>(og + b * nv, nv) = pinocchio::computeGeneralizedGravity(model, data, s.q);
      Eigen::Map<Eigen::VectorXd>(on + b * nv, nv) = pinocchio::rnea(model, data, s.q, s.v, s.a);
    });
  }

 private:
  py::ssize_t batch(const Array& Q) const {
    if (Q.ndim() != 2 || Q.shape(1) != model_.nq)
      throw py::value_error("Q must have shape (B, " + std::to_string(model_.nq) + ")");
    return Q.shape(0);
  }
  // The model a dynamics call computes with: this core's, or (``gravity`` given) ``copy``, made from it with that
  // gravity and no angular part (dynamics.with_gravity); read by every thread, written by none.
  const Model& weighed(const Gravity& gravity, std::unique_ptr<Model>& copy) const {
    if (!gravity) return model_;
    copy = std::make_unique<Model>(model_);
    copy->gravity = pinocchio::Motion(*gravity, Eigen::Vector3d::Zero());
    return *copy;
  }
  void no_mimic(const char* what) const {
    if (model_.nvExtended != model_.nv)
      throw py::value_error(std::string(what) + " does not take a model with mimic joints (the numpy path computes them)");
  }
  // M as Pinocchio's Python crba answers it (its binding's three steps).
  static const Eigen::MatrixXd& mass_matrix(const Model& model, Data& data, const Eigen::VectorXd& q) {
    data.M.fill(0.0);
    pinocchio::crba(model, data, Ref(q), pinocchio::Convention::LOCAL);
    pinocchio::make_symmetric(data.M);
    return data.M;
  }
  void check_frame(long f) const {
    if (f < 0 || f >= model_.nframes) throw py::value_error("frame id " + std::to_string(f) + " is out of range");
  }
  void check_joint(long j) const {
    if (j < 0 || j >= model_.njoints) throw py::value_error("joint id " + std::to_string(j) + " is out of range");
  }

  // Room for one configuration's q and Jacobian.
  struct Buffers {
    explicit Buffers(const Model& model) : q(model.nq), J(6, model.nv) {}
    Eigen::VectorXd q;
    Data::Matrix6x J;
  };

  // ``body(data, q, J, b)`` for every b in [0, B): the batch cut into ``threads`` contiguous parts (run_with).
  template <typename Body>
  void run(py::ssize_t B, int threads, Body body) {
    const py::ssize_t T = std::max(thread_count(B, threads), 1);
    run_with(
        B, threads, (B + T - 1) / T, [this] { return Buffers(model_); },
        [&](Data& data, Buffers& buffers, py::ssize_t b) { body(data, buffers.q, buffers.J, b); });
  }

  // Room for one configuration's q, v and a third vector (a or τ).
  struct State {
    explicit State(const Model& model) : q(model.nq), v(model.nv), a(model.nv) {}
    // configuration b of the (B, nq) and (B, nv) arrays given (null: not read)
    void load(const double* Q, const double* V, const double* A, py::ssize_t b) {
      const auto nq = q.size(), nv = v.size();
      q = Eigen::Map<const Eigen::VectorXd>(Q + b * nq, nq);
      if (V != nullptr) v = Eigen::Map<const Eigen::VectorXd>(V + b * nv, nv);
      if (A != nullptr) a = Eigen::Map<const Eigen::VectorXd>(A + b * nv, nv);
    }
    Eigen::VectorXd q, v, a;
  };

  // ``body(data, state, b)`` for every b in [0, B): the batch cut into ``threads`` contiguous parts (run_with).
  template <typename Body>
  void run_states(py::ssize_t B, int threads, Body body) {
    const py::ssize_t T = std::max(thread_count(B, threads), 1);
    run_with(B, threads, (B + T - 1) / T, [this] { return State(model_); }, body);
  }

  // ``body(data, scratch, b)`` for every b in [0, B): on ``threads`` threads (the caller's one of them), each with
  // one Data and its own ``scratch = make()``, taking ``chunk`` consecutive b at a time until none is left; the GIL
  // released throughout (kinserve::run_parts).
  template <typename Make, typename Body>
  void run_with(py::ssize_t B, int threads, py::ssize_t chunk, Make make, Body body) {
    kinserve::run_parts(B, thread_count(B, threads), chunk, [&](auto each) {
      auto data = idle_.take([this] { return std::make_unique<Data>(model_); });
      auto scratch = make();
      each([&](py::ssize_t b) { body(*data, scratch, b); });
    });
  }

  Model model_;
  kinserve::IdlePool<Data> idle_;
};

}  // namespace

PYBIND11_MODULE(_core, m) {
  m.doc() = "kinserve's compiled batch core: Pinocchio forward kinematics, frame Jacobians, dynamics and IK over batches, GIL released";
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  m.attr("MAX_THREADS") = kMaxThreads;
  register_collider(m);  // self-collision batches: src/collide.cpp
  py::class_<IKOptions>(m, "IKOptions", "What an IK batch solves for, and the method's constants (app/kinematics/ik.py)")
      .def(py::init<>())
      .def_readwrite("frame_id", &IKOptions::frame_id)
      .def_readwrite("point", &IKOptions::point)
      .def_readwrite("coordinate", &IKOptions::coordinate)
      .def_readwrite("circular", &IKOptions::circular)
      .def_readwrite("lower", &IKOptions::lower)
      .def_readwrite("upper", &IKOptions::upper)
      .def_readwrite("angular", &IKOptions::angular)
      .def_readwrite("full_turn", &IKOptions::full_turn)
      .def_readwrite("axes", &IKOptions::axes)
      .def_readwrite("position_tolerance", &IKOptions::position_tolerance)
      .def_readwrite("orientation_tolerance", &IKOptions::orientation_tolerance)
      .def_readwrite("max_iterations", &IKOptions::max_iterations)
      .def_readwrite("joint_limits", &IKOptions::joint_limits)
      .def_readwrite("random_seed", &IKOptions::random_seed)
      .def_readwrite("damping", &IKOptions::damping)
      .def_readwrite("lambda_min", &IKOptions::lambda_min)
      .def_readwrite("progress", &IKOptions::progress)
      .def_readwrite("max_step", &IKOptions::max_step)
      .def_readwrite("at_limit", &IKOptions::at_limit)
      .def_readwrite("stall", &IKOptions::stall)
      .def_readwrite("nearest", &IKOptions::nearest)
      .def_readwrite("fanout", &IKOptions::fanout);
  m.def(
      "uniforms",
      [](uint64_t seed, const Int64s& targets, const Int64s& attempts, int n) {
        if (targets.ndim() != 1 || attempts.ndim() != 1 || targets.shape(0) != attempts.shape(0) || n < 0)
          throw py::value_error("targets and attempts must be one-dimensional, of one length");
        Out out({targets.shape(0), static_cast<py::ssize_t>(n)});
        auto u = out.mutable_unchecked<2>();
        for (py::ssize_t i = 0; i < targets.shape(0); ++i)
          for (int j = 0; j < n; ++j)
            u(i, j) = uniform(seed, static_cast<uint64_t>(targets.at(i)), static_cast<uint64_t>(attempts.at(i)), static_cast<uint64_t>(j));
        return out;
      },
      py::arg("seed"), py::arg("targets"), py::arg("attempts"), py::arg("n"),
      "The draws IK restarts start from (ik.uniforms, computed as the solver does): (M, n), uniform in [0, 1)");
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
      .def("chain_jacobians", &Core::chain_jacobians, py::arg("Q"), py::arg("joint_id"), py::arg("placement"),
           py::arg("J").noconvert(), py::arg("poses").noconvert(), py::arg("threads") = 1)
      .def("placed_jacobians", &Core::placed_jacobians, py::arg("Q"), py::arg("frame_id"), py::arg("other_id"),
           py::arg("J").noconvert(), py::arg("poses").noconvert(), py::arg("rotations").noconvert(), py::arg("threads") = 1)
      .def("inverse_dynamics", &Core::inverse_dynamics, py::arg("Q"), py::arg("V"), py::arg("A"), py::arg("tau").noconvert(),
           py::arg("gravity") = py::none(), py::arg("threads") = 1)
      .def("gravity_torques", &Core::gravity_torques, py::arg("Q"), py::arg("g").noconvert(), py::arg("gravity") = py::none(),
           py::arg("threads") = 1)
      .def("mass_matrices", &Core::mass_matrices, py::arg("Q"), py::arg("M").noconvert(), py::arg("threads") = 1)
      .def("forward_dynamics", &Core::forward_dynamics, py::arg("Q"), py::arg("V"), py::arg("tau"), py::arg("qddot").noconvert(),
           py::arg("gravity") = py::none(), py::arg("threads") = 1)
      .def("dynamics_terms", &Core::dynamics_terms, py::arg("Q"), py::arg("V"), py::arg("M").noconvert(), py::arg("C").noconvert(),
           py::arg("g").noconvert(), py::arg("nle").noconvert(), py::arg("gravity") = py::none(), py::arg("threads") = 1)
      .def("ik", &Core::ik, py::arg("options"), py::arg("targets"), py::arg("starts"), py::arg("ranges"), py::arg("numbers"),
           py::arg("which"), py::arg("restarts"), py::arg("q").noconvert(), py::arg("p").noconvert(), py::arg("R").noconvert(),
           py::arg("e").noconvert(), py::arg("score").noconvert(), py::arg("success").noconvert(), py::arg("counts").noconvert(),
           py::arg("threads") = 1);
}
