#pragma once
// A counting replacement of the global operator new (tests/common/allocation_counter.cpp),
// linked into the test executables that check "no heap allocation per cycle".

namespace ccs_test {

/// Number of global operator new calls since the program started, every form counted once
/// (plain, array, aligned; throwing and nothrow).
[[nodiscard]] long allocation_count() noexcept;

}  // namespace ccs_test
