// What src/core.cpp and src/collide.cpp share to run a batch of B items over threads: how many threads, a pool of
// idle per-thread workspaces, and the runner.
#pragma once

#include <pybind11/pybind11.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

namespace kinserve {

constexpr int kMaxThreads = 64;

// The threads a batch of ``B`` items asked to use ``threads`` runs on: 1 to kMaxThreads, and no more than B.
inline int thread_count(pybind11::ssize_t B, int threads) {
  return static_cast<int>(std::min<pybind11::ssize_t>(std::clamp(threads, 1, kMaxThreads), B));
}

// Idle per-thread workspaces (a pinocchio::Data, ...) kept between calls, at most ``max_idle``; thread-safe.
template <typename T>
class IdlePool {
 public:
  explicit IdlePool(int max_idle) : max_idle_(std::max(0, max_idle)) {}

  // One workspace for as long as this holder lives: an idle one, else ``make()``; kept again when the holder goes
  // (however the holder's scope is left), while fewer than ``max_idle`` are idle.
  class Lent {
   public:
    Lent(IdlePool& pool, std::unique_ptr<T> item) : pool_(pool), item_(std::move(item)) {}
    Lent(const Lent&) = delete;
    Lent& operator=(const Lent&) = delete;
    ~Lent() { pool_.give(std::move(item_)); }
    T& operator*() const { return *item_; }

   private:
    IdlePool& pool_;
    std::unique_ptr<T> item_;
  };

  template <typename Make>
  Lent take(Make make) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!idle_.empty()) {
        std::unique_ptr<T> item = std::move(idle_.back());
        idle_.pop_back();
        return Lent(*this, std::move(item));
      }
    }
    return Lent(*this, make());
  }

 private:
  void give(std::unique_ptr<T> item) noexcept {
    try {
      std::lock_guard<std::mutex> lock(mutex_);
      if (static_cast<int>(idle_.size()) < max_idle_) idle_.push_back(std::move(item));
    } catch (...) {  // no room to keep it: it goes
    }
  }

  std::mutex mutex_;
  std::vector<std::unique_ptr<T>> idle_;
  int max_idle_;
};

// ``part(each)`` on ``T`` threads (the caller's one of them), the GIL released. Each thread's ``part`` sets up
// what it needs (its own Data, its scratch) and calls ``each(body)``, which runs ``body(b)`` for the b of [0, B)
// it claims, ``chunk`` consecutive ones at a time, until none is left. The first error a thread raises stops the
// others at their next claim and is rethrown here once every thread has returned.
template <typename Part>
void run_parts(pybind11::ssize_t B, int T, pybind11::ssize_t chunk, Part part) {
  if (B == 0) return;
  pybind11::gil_scoped_release release;
  std::vector<std::exception_ptr> errors(static_cast<size_t>(T));
  std::atomic<pybind11::ssize_t> next{0};
  auto thread_part = [&](int k) {
    try {
      part([&](auto&& body) {
        for (pybind11::ssize_t lo = next.fetch_add(chunk); lo < B; lo = next.fetch_add(chunk))
          for (pybind11::ssize_t b = lo, hi = std::min(lo + chunk, B); b < hi; ++b) body(b);
      });
    } catch (...) {
      errors[static_cast<size_t>(k)] = std::current_exception();
      next.store(B);  // the others stop at their next claim
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(static_cast<size_t>(T - 1));
  try {
    for (int k = 1; k < T; ++k) pool.emplace_back(thread_part, k);
  } catch (...) {  // a thread could not start: the ones started stop, and the error is the caller's
    next.store(B);
    for (auto& t : pool) t.join();
    throw;
  }
  thread_part(0);
  for (auto& t : pool) t.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace kinserve
