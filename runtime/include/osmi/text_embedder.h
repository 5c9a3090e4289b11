// Text-embedding providers: turn an instruction or a scene description into the h_llp / h_vci
// vectors the model takes (spec §2 rows 3-4). The paper's providers (GPT-3.5 paraphrase + ada-002,
// GPT-4V + ada-002) are remote services and stay outside the runtime; a robot either feeds their
// vectors (.npy / memory) or uses an offline provider that the model was trained with.
//
// "osmi-hash-v1" (HashTextEmbedder), the offline provider of the demo model, is defined exactly so
// that models/text_embed.py computes bit-identical vectors:
//   1. bytes = UTF-8 of the text; ASCII 'A'-'Z' are lower-cased; a token is a maximal run of bytes
//      that are ASCII letters/digits or >= 0x80 (so non-English words stay whole).
//   2. features: "u:" + token for every token, and "b:" + token_i + " " + token_{i+1} for every
//      adjacent pair, in order.
//   3. h = FNV-1a 64 of the feature's bytes; out[h % dim] += ((h >> 32) & 1) ? -1 : +1.
//   4. out /= sqrt(sum out^2) computed in double (unit norm, as ada-002 vectors are); a text with
//      no token is an error.
#pragma once
#include <cstddef>
#include <string>
#include <string_view>

#include "osmi/status.h"

namespace osmi {

class TextEmbedder {
 public:
  virtual ~TextEmbedder() = default;
  virtual const char* name() const = 0;
  virtual int dim() const = 0;
  // Writes dim() floats. No allocation.
  virtual Status embed(std::string_view text, float* out) const = 0;
};

class HashTextEmbedder final : public TextEmbedder {
 public:
  explicit HashTextEmbedder(int dim) : dim_(dim) {}
  const char* name() const override { return "osmi-hash-v1"; }
  int dim() const override { return dim_; }
  Status embed(std::string_view text, float* out) const override;

 private:
  int dim_;
};

}  // namespace osmi
