// Checkpoint check (spec §6.3): the safetensors file must hold exactly the expected keys with the
// expected shapes for its config. Every problem is reported at once, each named, in one line.
#pragma once
#include <string>

#include "graph/config.h"
#include "graph/osmi3d_graph.h"
#include "osmi/status.h"
#include "safetensors.h"

namespace osmi::convert {

// Config from `config_path` and/or __metadata__["config"] (spec §15: either source); when both
// are given they must parse to the same config (else an error naming the first differing field);
// neither is an error.
Status resolve_config(const st::File& file, const std::string& config_path,
                      graph::ModelConfig* out);

// The offline text encoder named by __metadata__["text_encoder"] (empty when the key is absent:
// the model then takes h_llp/h_vci vectors only). A name the runtime does not implement
// (osmi/model.h kKnownTextEncoders) is an error naming it and the known ones. Other metadata keys
// stay ignored, as before (writers add their own, e.g. "format": "pt").
Status resolve_text_encoder(const st::File& file, std::string* out);

// Compares the file with expected_weights(config): missing, unexpected, mis-shaped and
// wrongly typed tensors are all listed; F32/F16/BF16 are converted to float32; any non-finite
// value is rejected naming the key. `*.bn.num_batches_tracked` (I64 scalar) is optional and
// ignored.
Status read_checkpoint(const st::File& file, const graph::ModelConfig& config,
                       graph::WeightMap* out);

}  // namespace osmi::convert
