// A caller's own text embedder (a robot's ada-002 client, say) for the pipeline tests: its name is
// not a built-in encoder, so a model that records none accepts it (Pipeline::create). It computes
// osmi-hash-v1 vectors; `poison` (non-zero) is written into element 1, to test the NaN check.
#pragma once
#include <string_view>

#include "osmi/text_embedder.h"

namespace osmi::test {

class CallersEmbedder final : public TextEmbedder {
 public:
  explicit CallersEmbedder(int dim, float poison = 0) : hash_(dim), poison_(poison) {}
  const char* name() const override { return "callers-own-embedder"; }
  int dim() const override { return hash_.dim(); }
  Status embed(std::string_view text, float* out) const override {
    Status s = hash_.embed(text, out);
    if (poison_ != 0) out[1] = poison_;
    return s;
  }

 private:
  HashTextEmbedder hash_;
  float poison_;
};

}  // namespace osmi::test
