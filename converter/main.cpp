// osmi-convert: PyTorch safetensors checkpoint -> .osmi model file (spec §16).
#include <cstdio>
#include <cstring>
#include <map>
#include <string>

#include "convert.h"

namespace {

constexpr const char* kUsage =
    "usage: osmi-convert --weights W.safetensors [--config C.json] [--darknet-img D.weights] "
    "[--darknet-seg D.weights] [--sequential-plan] [--winograd-weights] -o M.osmi\n"
    "       osmi-convert --plan-only (--config C.json | --weights W.safetensors) [--sequential-plan]\n"
    "                    [--winograd-weights]\n"
    "  --winograd-weights  also store the Winograd transform of every 3x3 conv the CPU runtime\n"
    "                      runs as Winograd (16/9 of those weights at stride 1, 4x where it runs\n"
    "                      F(4x4, 3x3), 25/9 at stride 2: +1.51 GB for the paper config), so a\n"
    "                      Session maps it instead of\n"
    "                      converting it at create\n";

int fail(const std::string& message) {
  std::fprintf(stderr, "osmi-convert: %s\n", message.c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  osmi::convert::ConvertOptions o;
  const std::map<std::string, std::string*> valued = {
      {"--weights", &o.weights},         {"--config", &o.config},
      {"--darknet-img", &o.darknet_img}, {"--darknet-seg", &o.darknet_seg},
      {"-o", &o.output},                 {"--output", &o.output}};
  std::map<std::string, bool> seen;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "-h" || arg == "--help") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (arg == "--plan-only") {
      o.plan_only = true;
      continue;
    }
    if (arg == "--sequential-plan") {  // smaller arena; the DarkNets then never run side by side
      o.sequential_plan = true;
      continue;
    }
    if (arg == "--winograd-weights") {
      o.winograd_weights = true;
      continue;
    }
    auto it = valued.find(arg);
    if (it == valued.end())
      return fail(arg.rfind("-", 0) == 0 ? "unknown flag '" + arg + "' (see --help)"
                                         : "unexpected argument '" + arg + "' (see --help)");
    if (i + 1 >= argc) return fail(arg + " needs a value");
    const std::string canonical = it->second == &o.output ? "-o" : arg;
    if (seen[canonical]) return fail(arg + " given twice");
    seen[canonical] = true;
    *it->second = argv[++i];
    if (it->second->empty()) return fail(arg + " needs a non-empty value");
  }
  if (o.plan_only && !o.output.empty()) return fail("--plan-only writes no file; drop -o");
  osmi::convert::ConvertSummary summary;
  osmi::Status s = osmi::convert::convert(o, &summary);
  if (!s.ok()) return fail(s.message());
  std::printf("%s\n", osmi::convert::summary_line(o, summary).c_str());
  return 0;
}
