// The Monte-Carlo campaign (issue 11): one draw of the default spec's [campaign] (0.5 s of the
// path at 50 kHz, the drawn machine measured through the model's kinematics, friction, drive
// lag, singularity scan and sampled-loop check included), and the default's 8 draws on 1 and 2
// threads (the scaling the issue asks: >= 1.8x on 2 cores).
// Run: build/bench/bench_campaign --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <cmath>
#include <fstream>
#include <memory>
#include <numeric>
#include <sstream>
#include <string>

#include "specs/hinf_norm.h"
#include "specs/spec_file.h"
#include "synthesis/campaign.h"
#include "synthesis/verify.h"

namespace {

using namespace ccs;

const SpecFile& default_spec() {
  static const SpecFile s =
      load_spec_file(std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs_generated.toml");
  return s;
}

// Table V controller 1: a static law of the same speed class as K* (K* itself needs the design,
// whose searches take seconds and are not what is measured here).
DiscreteController law() {
  return DiscreteController::static_gain(table_v_controllers()[0].second);
}

// One draw per iteration, cycling through the first 8 of spec's campaign.
void time_draws(benchmark::State& state, const SpecFile& spec) {
  const DiscreteController k = law();
  std::int64_t i = 0;
  for (auto _ : state) {
    ccs::clear_hinf_memo();  // cold, as a draw of a new machine is
    benchmark::DoNotOptimize(run_campaign_draw(spec, k, i++ % 8));
  }
}

// The draw with the plant integrated by classical RK4 ([verification] integrator = "rk4").
void BM_CampaignDraw(benchmark::State& state) {
  SpecFile spec = default_spec();
  spec.verification->frozen_model = false;
  time_draws(state, spec);
}
BENCHMARK(BM_CampaignDraw)->Unit(benchmark::kMillisecond)->UseRealTime();

// The same draw with RK4 on the model evaluated once per step (integrator =
// "rk4_frozen_model"), as the default spec ships.
void BM_CampaignDrawFrozenModel(benchmark::State& state) {
  SpecFile spec = default_spec();
  spec.verification->frozen_model = true;
  time_draws(state, spec);
}
BENCHMARK(BM_CampaignDrawFrozenModel)->Unit(benchmark::kMillisecond)->UseRealTime();

// Issue 11's unit: one draw over the whole 4 s path (200,000 ticks at 50 kHz), as the default
// spec ships it otherwise, so that the per-draw work (the drawn machine's singularity scan and
// its sampled-loop check at 41 poses) counts once and not eight times.
void BM_CampaignDraw4s(benchmark::State& state) {
  SpecFile spec = default_spec();
  spec.campaign->duration_s = 4.0;
  time_draws(state, spec);
}
BENCHMARK(BM_CampaignDraw4s)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();

// The same draw as a campaign of several draws runs it: the path's ticks read once beforehand
// (run_campaign_draws() does so for four draws or more) and shared.
void BM_CampaignDraw4sSharedReference(benchmark::State& state) {
  SpecFile spec = default_spec();
  spec.campaign->duration_s = 4.0;
  const ReferencePath path = spec.verification->make_path();
  const auto ticks = std::make_shared<const ReferenceTicks>(tabulate_reference(
      path, spec.servo_rate_hz,
      static_cast<std::size_t>(std::llround(path.duration() * spec.servo_rate_hz))));
  const std::vector<DiscreteController> k = {law()};
  std::int64_t i = 0;
  for (auto _ : state) {
    ccs::clear_hinf_memo();
    benchmark::DoNotOptimize(run_campaign_draw(spec, k, i++ % 8, ticks));
  }
}
BENCHMARK(BM_CampaignDraw4sSharedReference)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime();

void BM_Campaign8(benchmark::State& state) {
  const SpecFile& spec = default_spec();
  const DiscreteController k = law();
  std::vector<std::int64_t> idx(8);
  std::iota(idx.begin(), idx.end(), std::int64_t{0});
  for (auto _ : state) {
    ccs::clear_hinf_memo();
    benchmark::DoNotOptimize(run_campaign_draws(spec, k, idx, static_cast<int>(state.range(0))));
  }
}
BENCHMARK(BM_Campaign8)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
