// osmi bench --host-floors' statistics (tools/cli/host_floors.cpp) on synthetic run times, where
// every figure is known exactly: the percentiles, the slow runs (over 1.3x the series' p50) and
// the slow runs shared with the model's at the same index.
#include <gtest/gtest.h>

#include "cli/host_floors.h"

namespace cli = osmi::cli;

namespace {

cli::HostFloors synthetic() {
  cli::HostFloors h;
  h.stream_bytes = 4096;
  h.checksum = 7;
  // p50 of {1, 1, 1, 2, 1} is 1: runs 3 (model) slow.
  h.series.push_back({"model", 1, {1.0, 1.0, 1.0, 2.0, 1.0}});
  // p50 2: runs 1 and 3 over 2.6; run 3 is the model's slow one.
  h.series.push_back({"register", 5, {2.0, 3.0, 2.0, 2.7, 2.0}});
  // p50 1: run 0 slow, not beside a slow inference; 1.3 exactly is not over 1.3x.
  h.series.push_back({"stream", 2, {1.5, 1.0, 1.3, 1.0, 1.0}});
  return h;
}

}  // namespace

TEST(HostFloors, CountsSlowRunsAndThoseBesideTheModels) {
  const nlohmann::json j = cli::host_floors_json(synthetic(), true);
  EXPECT_EQ(j.at("stream_bytes").get<size_t>(), 4096u);
  EXPECT_EQ(j.at("slow_factor").get<double>(), 1.3);
  const nlohmann::json& s = j.at("series");
  EXPECT_EQ(s.at("model").at("slow").get<long>(), 1);
  EXPECT_EQ(s.at("model").at("slow_beside_model").get<long>(), 1);
  EXPECT_EQ(s.at("register").at("slow").get<long>(), 2);
  EXPECT_EQ(s.at("register").at("slow_beside_model").get<long>(), 1);
  EXPECT_EQ(s.at("stream").at("slow").get<long>(), 1);
  EXPECT_EQ(s.at("stream").at("slow_beside_model").get<long>(), 0);
  EXPECT_EQ(s.at("register").at("reps").get<long>(), 5);
  EXPECT_EQ(s.at("register").at("runs").get<size_t>(), 5u);
  EXPECT_DOUBLE_EQ(s.at("register").at("p50_ms").get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(s.at("register").at("max_ms").get<double>(), 3.0);
  // Linear interpolation between closest ranks: p99 of 5 runs lies at rank 3.96.
  EXPECT_NEAR(s.at("register").at("p99_ms").get<double>(), 2.7 + 0.96 * 0.3, 1e-12);
  EXPECT_NEAR(s.at("register").at("p99_over_p50").get<double>(), (2.7 + 0.96 * 0.3) / 2.0, 1e-12);
  EXPECT_EQ(s.at("stream").at("samples_ms").size(), 5u);
}

TEST(HostFloors, SamplesOnlyWhenAsked) {
  const nlohmann::json j = cli::host_floors_json(synthetic(), false);
  EXPECT_FALSE(j.at("series").at("model").contains("samples_ms"));
}

TEST(HostFloors, InterleavedLoopStopsAtAFailedRun) {
  int calls = 0;
  const cli::HostFloors h = cli::run_host_floors(10, 0.05, 1 << 16, [&] { return ++calls > 3 ? -1.0 : 0.05; });
  ASSERT_EQ(h.series.size(), 4u);
  for (const cli::FloorSeries& f : h.series) EXPECT_EQ(f.ms.size(), 3u) << f.name;
  EXPECT_EQ(h.stream_bytes, size_t(1) << 16);
  EXPECT_EQ(h.series[0].name, "model");
}
