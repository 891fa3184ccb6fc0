// The batch runner src/core.cpp and src/collide.cpp share: a batch of B items split over threads.
#pragma once

#include <pybind11/pybind11.h>

#include <algorithm>
#include <atomic>
#include <exception>
#include <thread>
#include <vector>

namespace kinserve {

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
