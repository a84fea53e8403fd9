#pragma once
// Internal to synthesis/: the one way its independent tasks share the cores (the design's
// samples and K*'s checks, exact lambda's specs, the verification's runs).

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

#include "support/heap_pages.h"

namespace ccs::synthesis_detail {

/// Runs call(context, i) for every i in 0..n-1 on the process's worker threads and the calling
/// one, each index once, taken in increasing order; returns when all have run. call must not
/// throw. Returns false, having run nothing, when the workers are busy with another call (a
/// nested or concurrent one) or cannot be used (none could be started, or this process is a
/// fork of the one that started them): the caller then shares the work some other way.
/// Defined in synthesis/worker_pool.cpp.
bool run_on_worker_pool(std::size_t n, void (*call)(void*, std::size_t), void* context) noexcept;

/// Where for_each_index_parallel runs when the worker pool is busy or cannot be used.
enum class WhenPoolBusy { kOwnThreads, kThisThread };

/// Runs fn(0..n-1) on up to hardware_concurrency() threads (this one included), each index
/// once, taken in increasing order. Each index must write only its own results, so the outcome
/// is the serial one; the exception of the lowest index that threw is rethrown after all have
/// run. The threads are the process's worker pool (started once, so that no thread is created
/// per call: on Linux a new thread waits for the dynamic loader's lock while another thread is
/// in dlopen()); when the pool is busy, threads of this call's own, or with kThisThread this
/// thread alone (for tasks of a millisecond, which a new thread would cost more than it
/// gains, as in a call nested in a pool task).
template <class F>
void for_each_index_parallel(std::size_t n, F&& fn, WhenPoolBusy busy = WhenPoolBusy::kOwnThreads) {
  std::vector<std::exception_ptr> errors(n);
  auto one = [&](std::size_t i) {
    try {
      fn(i);
    } catch (...) {
      errors[i] = std::current_exception();
    }
  };
  using One = decltype(one);
  const auto call = [](void* context, std::size_t i) { (*static_cast<One*>(context))(i); };
  const bool pool_ran = n > 1 && run_on_worker_pool(n, call, &one);
  if (n == 1) {
    one(0);
  } else if (n > 1 && !pool_ran && busy == WhenPoolBusy::kThisThread) {
    for (std::size_t i = 0; i < n; ++i) one(i);
  } else if (n > 1 && !pool_ran) {
    const std::size_t workers =
        std::min<std::size_t>(n, std::max(1u, std::thread::hardware_concurrency()));
    std::atomic<std::size_t> next{0};
    auto work = [&] {
      for (std::size_t i = next++; i < n; i = next++) one(i);
    };
    std::vector<std::thread> pool;
    try {
      pool.reserve(workers);
      for (std::size_t w = 1; w < workers; ++w)
        pool.emplace_back([&work] {
          back_thread_heap_with_huge_page();
          work();
        });
    } catch (...) {
      // No thread (std::system_error) or no memory for one: the started ones and this one
      // share the work; the started threads must be joined before anything unwinds.
    }
    work();
    for (auto& t : pool) t.join();
  }
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace ccs::synthesis_detail
