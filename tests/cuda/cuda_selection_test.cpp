// Device selection with the CUDA backend built (issue 9 item 1/2): without a visible device,
// Device::kCuda fails at Session::create with one line naming the CUDA error, and kAuto runs on
// the CPU and says so; with a device, kAuto picks it. Exactly one of each pair runs; the other
// reports SKIPPED with the reason.
#include <gtest/gtest.h>

#include <memory>

#include "gpu_probe.h"
#include "osmi/session.h"
#include "test_models.h"

namespace osmi::test {
namespace {

LoadedImage small_model() { return load_image(cuda_all_ops(1).finish()); }

TEST(CudaSelection, CudaWithoutADeviceFailsAtCreateWithOneLine) {
  const std::string why = no_gpu_reason();
  if (why.empty()) GTEST_SKIP() << "a CUDA device is visible; the no-device path is not reachable here";
  LoadedImage li = small_model();
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  SessionOptions o;
  o.device = Device::kCuda;
  std::unique_ptr<Session> s;
  const Status st = Session::create(*li.model, o, &s);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.code(), StatusCode::kUnimplemented);
  EXPECT_EQ(st.message(), "no CUDA device visible: " + why);
  EXPECT_EQ(st.message().find('\n'), std::string::npos);
  EXPECT_EQ(s, nullptr);
}

TEST(CudaSelection, AutoWithoutADeviceRunsOnTheCpuAndSaysSo) {
  const std::string why = no_gpu_reason();
  if (why.empty()) GTEST_SKIP() << "a CUDA device is visible; auto picks it (AutoPicksTheVisibleDevice)";
  LoadedImage li = small_model();
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  SessionOptions o;
  o.device = Device::kAuto;
  std::unique_ptr<Session> s;
  const Status st = Session::create(*li.model, o, &s);
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_EQ(s->device(), Device::kCpu);
  EXPECT_EQ(s->device_note(), "auto: no CUDA device visible (" + why + "); running on the CPU");
  EXPECT_TRUE(s->run().ok());
}

TEST(CudaSelection, AutoPicksTheVisibleDevice) {
  const std::string why = no_gpu_reason();
  if (!why.empty()) GTEST_SKIP() << "no CUDA device visible: " << why;
  LoadedImage li = small_model();
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  SessionOptions o;
  o.device = Device::kAuto;
  std::unique_ptr<Session> s;
  const Status st = Session::create(*li.model, o, &s);
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_EQ(s->device(), Device::kCuda);
  EXPECT_EQ(s->device_note().rfind("auto: CUDA device ", 0), 0u) << s->device_note();
}

TEST(CudaSelection, ReferenceKernelsAreRefusedOnCuda) {
  const std::string why = no_gpu_reason();
  if (!why.empty()) GTEST_SKIP() << "no CUDA device visible: " << why;
  LoadedImage li = small_model();
  ASSERT_TRUE(li.status.ok()) << li.status.message();
  SessionOptions o;
  o.device = Device::kCuda;
  o.reference_kernels = true;
  std::unique_ptr<Session> s;
  const Status st = Session::create(*li.model, o, &s);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "reference_kernels run on the CPU backend only; use device cpu to bisect");
}

}  // namespace
}  // namespace osmi::test
