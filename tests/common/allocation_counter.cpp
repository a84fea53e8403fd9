// Counting replacements of every form of the global operator new/delete; see
// allocation_counter.h. One definition per test executable that links this file.
//
// All of them must be replaced together: a form left to the runtime (say the nothrow new that
// std::stable_sort's temporary buffer uses) would hand out the runtime's block and have it freed
// by our delete, which AddressSanitizer reports as alloc-dealloc-mismatch. Here every block
// comes from malloc/aligned_alloc and every delete form is free().
#include "tests/common/allocation_counter.h"

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

namespace {

std::atomic<long> g_allocations{0};

// One counted allocation; `alignment` 0 means the default (malloc's) alignment. Follows the
// standard's contract for the throwing forms: on failure, call the new-handler and retry, or
// throw std::bad_alloc when there is none.
void* counted_allocate(std::size_t n, std::size_t alignment) {
  ++g_allocations;
  // A zero-size request still needs a unique pointer; aligned_alloc also wants the size to be
  // a multiple of the alignment.
  const std::size_t size =
      alignment == 0 ? std::max<std::size_t>(n, 1)
                     : (std::max<std::size_t>(n, 1) + alignment - 1) / alignment * alignment;
  for (;;) {
    void* p = alignment == 0 ? std::malloc(size) : std::aligned_alloc(alignment, size);
    if (p) return p;
    const std::new_handler handler = std::get_new_handler();
    if (!handler) throw std::bad_alloc();
    handler();
  }
}

// The nothrow forms behave as the throwing ones, with nullptr instead of the exception.
void* counted_allocate_nothrow(std::size_t n, std::size_t alignment) noexcept {
  try {
    return counted_allocate(n, alignment);
  } catch (const std::bad_alloc&) {
    return nullptr;
  }
}

std::size_t alignment_in_bytes(std::align_val_t a) { return static_cast<std::size_t>(a); }

}  // namespace

// Allocation: plain, array, aligned, each throwing and nothrow.
void* operator new(std::size_t n) { return counted_allocate(n, 0); }
void* operator new[](std::size_t n) { return counted_allocate(n, 0); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  return counted_allocate_nothrow(n, 0);
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  return counted_allocate_nothrow(n, 0);
}
void* operator new(std::size_t n, std::align_val_t a) {
  return counted_allocate(n, alignment_in_bytes(a));
}
void* operator new[](std::size_t n, std::align_val_t a) {
  return counted_allocate(n, alignment_in_bytes(a));
}
void* operator new(std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  return counted_allocate_nothrow(n, alignment_in_bytes(a));
}
void* operator new[](std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  return counted_allocate_nothrow(n, alignment_in_bytes(a));
}

// Deallocation: every form, sized or not, aligned or not, frees what the forms above allocated.
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }

namespace ccs_test {
long allocation_count() noexcept { return g_allocations.load(); }
}  // namespace ccs_test
