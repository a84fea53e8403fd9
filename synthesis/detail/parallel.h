#pragma once
// Internal to synthesis/: the one way its independent tasks share the cores (the design's
// samples and K*'s checks, exact lambda's specs, the verification's runs).

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

namespace ccs::synthesis_detail {

/// Runs fn(0..n-1) on up to hardware_concurrency() threads (this one included), each index
/// once, taken in increasing order. Each index must write only its own results, so the outcome
/// is the serial one; the exception of the lowest index that threw is rethrown after all have
/// run.
template <class F>
void for_each_index_parallel(std::size_t n, F&& fn) {
  const std::size_t workers =
      std::min<std::size_t>(n, std::max(1u, std::thread::hardware_concurrency()));
  std::vector<std::exception_ptr> errors(n);
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    for (std::size_t i = next++; i < n; i = next++) {
      try {
        fn(i);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  try {
    pool.reserve(workers);
    for (std::size_t w = 1; w < workers; ++w) pool.emplace_back(work);
  } catch (...) {
    // No thread (std::system_error) or no memory for one: the started ones and this one share
    // the work; the started threads must be joined before anything unwinds.
  }
  work();
  for (auto& t : pool) t.join();
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace ccs::synthesis_detail
