// libFuzzer: the Darknet .weights reader (spec §7) over the tiny config's DarkNet.
#include <map>

#include "darknet_weights.h"
#include "graph/config.h"
#include "graph/weight_spec.h"

namespace {
struct Setup {
  osmi::graph::ModelConfig cfg;
  osmi::graph::WeightMap weights;
  Setup() {
    const char* tiny =
        R"({"H": 64, "W": 64, "w0": 1, "blocks": [1, 1, 1, 1, 1], "neck_blocks": 1, "d_sbae": 64, "h_sbae": 8,
            "ff_sbae": 32, "n_crs": 2, "d_llp": 16, "d_vci": 16, "d_os": 8, "d_ova": 16, "N_near": 10, "d": 32,
            "h": 4, "ff": 64, "n_enc": 2, "n_dec": 2, "N_q": 10})";
    if (!osmi::graph::parse_config(tiny, &cfg).ok()) __builtin_trap();
    for (const auto& w : osmi::graph::expected_weights(cfg)) weights[w.name].assign(size_t(w.numel()), 0.0f);
  }
};
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static Setup setup;
  osmi::graph::WeightMap w = setup.weights;
  int loaded = 0;
  (void)osmi::convert::load_darknet_buffer(data, size, "fuzz", setup.cfg, "sbae.vis_enc_img", &w, &loaded);
  return 0;
}
