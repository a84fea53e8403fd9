#pragma once
// Whether the test binary is built with ThreadSanitizer (GCC's __SANITIZE_THREAD__ or Clang's
// __has_feature): it does not support new threads in the child of a multi-threaded fork, so the
// tests of what a fork does with the process's threads skip themselves under it.

#if defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define CCS_TEST_UNDER_TSAN_FEATURE 1
#endif
#endif

namespace ccs_test {
#if defined(__SANITIZE_THREAD__) || defined(CCS_TEST_UNDER_TSAN_FEATURE)
inline constexpr bool kUnderThreadSanitizer = true;
#else
inline constexpr bool kUnderThreadSanitizer = false;
#endif
}  // namespace ccs_test
