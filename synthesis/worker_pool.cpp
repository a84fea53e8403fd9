// The process's worker threads for synthesis_detail::for_each_index_parallel (detail/parallel.h)
// and their early start (start_worker_threads(), design.h).
//
// Why a pool and not threads per call: creating a thread takes the dynamic loader's TLS lock
// (glibc's _dl_allocate_tls_init), which dlopen() holds while it loads and relocates a library.
// synthesize loads PLplot on a helper thread while the design runs, and each parallel part of the
// design waited for that load before it could start its second thread (found with strace -k).
// The pool's threads are started once, before that load, and then only woken.

#include <signal.h>
#include <unistd.h>

#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <new>
#include <thread>
#include <vector>

#include "support/async_signals.h"
#include "support/heap_pages.h"
#include "synthesis/design.h"
#include "synthesis/detail/parallel.h"

namespace ccs {
namespace {

class WorkerPool {
 public:
  WorkerPool() : pid_(::getpid()) {
    const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
    // The workers take no asynchronous signal (support/async_signals.h): those go to the
    // threads that write the outputs and clean them up.
    const AsyncSignalsBlockedHere blocked;
    try {
      for (unsigned w = 1; w < cores; ++w) threads_.emplace_back([this] { serve(); });
    } catch (...) {
      // Fewer workers (no thread or no memory): the ones started serve; none, and the calls
      // share the work with threads of their own as before.
    }
  }

  bool run(std::size_t n, void (*call)(void*, std::size_t), void* context) noexcept {
    // A fork has the pool's memory but none of its threads.
    if (threads_.empty() || ::getpid() != pid_) return false;
    Job job{n, call, context, {0}};
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      if (job_ != nullptr) return false;  // busy: a nested call, or another thread's
      job_ = &job;
      working_ = threads_.size();
      ++generation_;
    }
    wake_.notify_all();
    job.work();
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, [this] { return working_ == 0; });
    job_ = nullptr;
    return true;
  }

 private:
  struct Job {
    std::size_t n;
    void (*call)(void*, std::size_t);
    void* context;
    std::atomic<std::size_t> next;
    void work() noexcept {
      for (std::size_t i = next++; i < n; i = next++) call(context, i);
    }
  };

  [[noreturn]] void serve() noexcept {
    back_thread_heap_with_huge_page();
    std::uint64_t seen = 0;
    for (;;) {
      Job* job = nullptr;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        wake_.wait(lock, [&] { return generation_ != seen; });
        seen = generation_;
        job = job_;
      }
      job->work();
      bool last = false;
      {
        const std::lock_guard<std::mutex> lock(mutex_);
        last = --working_ == 0;
      }
      if (last) done_.notify_one();
    }
  }

  const pid_t pid_;
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  Job* job_ = nullptr;            // the call being served; null when the pool is free
  std::size_t working_ = 0;       // workers not yet done with job_
  std::uint64_t generation_ = 0;  // counts the calls, so that a worker serves each once
  std::vector<std::thread> threads_;
};

// Never destroyed: its threads wait on its members until the process ends (a static object's
// destructor would run at exit() while they still wait on them).
// Null when there is no memory for it: the calls then share their work as before.
WorkerPool* pool() noexcept {
  static WorkerPool* const p = new (std::nothrow) WorkerPool;
  return p;
}

}  // namespace

namespace synthesis_detail {
bool run_on_worker_pool(std::size_t n, void (*call)(void*, std::size_t), void* context) noexcept {
  WorkerPool* const p = pool();
  return p != nullptr && p->run(n, call, context);
}
}  // namespace synthesis_detail

void start_worker_threads() noexcept { (void)pool(); }

}  // namespace ccs
