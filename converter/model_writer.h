// Serialises a graph and its memory plan as the .osmi FlatBuffer (runtime/schema/osmi_model.fbs)
// plus the weights data section, for runtime/include/osmi/container_writer.h to wrap.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "arena_planner.h"
#include "graph/ir.h"
#include "osmi/status.h"

namespace osmi::convert {

inline constexpr const char* kProducer = "osmi-convert 0.1.0";

struct SerializedModel {
  std::vector<uint8_t> flatbuffer;
  std::vector<uint8_t> data;  // weights, each at a multiple of format::kDataAlignment
};

// `lifetimes` and `plan` cover the arena tensors (graph_lifetimes order). A graph without weight
// data (plan-only) cannot be serialised. `text_encoder` is recorded as Model.text_encoder when
// non-empty (the caller has checked it against the known names).
Status serialize_model(const graph::Graph& g, const GraphLifetimes& lifetimes,
                       const ArenaPlan& plan, SerializedModel* out,
                       const std::string& text_encoder = "");

}  // namespace osmi::convert
