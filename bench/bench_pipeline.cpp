// The whole linear pipeline on the shipped default spec (examples/mmt_3pprs.toml): parse, five
// samples, six specs each, the LP, K* recovery with its exact check, and all outputs written.
// BM_SynthesizeProcess runs the real `synthesize` executable (process start included), which is
// what the <= 100 ms target is about; the others split the time.
#include <benchmark/benchmark.h>
#include <spawn.h>
#include <sys/wait.h>

#include <filesystem>
#include <string>

#include "reports/reports.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"

extern char** environ;

namespace {

const std::string kSpec = std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml";

void BM_LoadSpec(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(ccs::load_spec_file(kSpec));
}
BENCHMARK(BM_LoadSpec)->Unit(benchmark::kMillisecond);

void BM_RunDesign(benchmark::State& state) {
  const ccs::SpecFile spec = ccs::load_spec_file(kSpec);
  for (auto _ : state) benchmark::DoNotOptimize(ccs::run_design(spec));
}
BENCHMARK(BM_RunDesign)->Unit(benchmark::kMillisecond);

// Exact-lambda optimization alone on the default case (its samples' loops, from the LP's lambda).
void BM_ExactLambdaDefault(benchmark::State& state) {
  const ccs::SpecFile spec = ccs::load_spec_file(kSpec);
  const ccs::DesignResult r = ccs::run_design(spec);
  std::vector<const ccs::StateSpace*> loops;
  for (const auto& s : r.samples) loops.push_back(s.usable ? &s.loop.H : nullptr);
  for (auto _ : state)
    benchmark::DoNotOptimize(ccs::optimize_exact_lambda(spec, loops, r.lp.lambda));
}
BENCHMARK(BM_ExactLambdaDefault)->Unit(benchmark::kMillisecond);

// The same on examples/lqr_contour_mix.toml, where the optimum moves off the LP's lambda.
void BM_ExactLambdaLqrMix(benchmark::State& state) {
  ccs::SpecFile spec =
      ccs::load_spec_file(std::string(CCS_SOURCE_DIR) + "/examples/lqr_contour_mix.toml");
  const ccs::DesignResult r = ccs::run_design(spec);
  std::vector<const ccs::StateSpace*> loops;
  for (const auto& s : r.samples) loops.push_back(s.usable ? &s.loop.H : nullptr);
  for (auto _ : state)
    benchmark::DoNotOptimize(ccs::optimize_exact_lambda(spec, loops, r.lp.lambda));
}
BENCHMARK(BM_ExactLambdaLqrMix)->Unit(benchmark::kMillisecond);

void BM_RunDesignAndWrite(benchmark::State& state) {
  const std::string dir = (std::filesystem::temp_directory_path() / "ccs_bench_pipeline").string();
  for (auto _ : state) {
    const ccs::SpecFile spec = ccs::load_spec_file(kSpec);
    const ccs::DesignResult r = ccs::run_design(spec);
    ccs::OutputOptions o;
    o.directory = dir;
    o.tool_version = "bench";
    benchmark::DoNotOptimize(ccs::write_design_outputs(spec, r, o));
  }
  std::filesystem::remove_all(dir);
}
BENCHMARK(BM_RunDesignAndWrite)->Unit(benchmark::kMillisecond);

void BM_SynthesizeProcess(benchmark::State& state) {
  const std::string exe = std::string(CCS_SYNTHESIZE_EXE);
  const std::string dir = (std::filesystem::temp_directory_path() / "ccs_bench_process").string();
  std::string a0 = exe, a1 = kSpec, a2 = "-o", a3 = dir, a4 = "--quiet", a5 = "--no-verify";
  char* argv[] = {a0.data(), a1.data(), a2.data(), a3.data(), a4.data(), a5.data(), nullptr};
  for (auto _ : state) {
    pid_t pid = 0;
    if (posix_spawn(&pid, exe.c_str(), nullptr, nullptr, argv, environ) != 0) {
      state.SkipWithError("posix_spawn failed");
      break;
    }
    int status = 0;
    waitpid(pid, &status, 0);
    if (!WIFEXITED(status) || WEXITSTATUS(status) > 1) {
      state.SkipWithError("synthesize failed");
      break;
    }
  }
  std::filesystem::remove_all(dir);
}
BENCHMARK(BM_SynthesizeProcess)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
