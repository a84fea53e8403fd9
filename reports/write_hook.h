#pragma once
// Internal test hook of write_design_outputs (not part of the public API): lets a test inject a
// failure at a chosen step and check that nothing half-written is left behind.

#include <functional>
#include <string>
#include <string_view>

namespace ccs::reports_detail {

/// Called before each step of write_design_outputs: stage "write" (a file about to be written
/// into the temporary folder; path = that file), "lock" (the folder's lock about to be taken;
/// path = the lock file), "rename" (a file or the whole folder about to be moved into place;
/// path = the destination) or "remove" (a file of the earlier design about to be removed; path
/// = that file). A hook that throws simulates a failure there. Not thread-safe: set it in
/// single-threaded tests only.
using WriteHook = std::function<void(std::string_view stage, const std::string& path)>;

/// Installs `hook` (an empty function removes it).
void set_write_hook(WriteHook hook);

/// Removes what a running write_design_outputs has created (what exit() would remove) and ends
/// the process with `status` by _exit(), from any thread: PLplot's fatal errors end the process
/// this way, so that no exit() handler or static destructor runs while other threads work.
[[noreturn]] void exit_now(int status) noexcept;

/// Blocks SIGINT, SIGTERM, SIGHUP and SIGQUIT on the calling thread (a helper thread), so that
/// the thread that writes the outputs, which installed the cleanup handlers, receives them.
void block_async_signals() noexcept;

}  // namespace ccs::reports_detail
