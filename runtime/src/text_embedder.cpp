#include "osmi/text_embedder.h"

#include <cmath>
#include <cstdint>

namespace osmi {
namespace {

constexpr uint64_t kFnvOffset = 0xcbf29ce484222325ULL, kFnvPrime = 0x100000001b3ULL;

inline bool token_byte(unsigned char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c >= 0x80;
}
inline unsigned char lower(unsigned char c) { return (c >= 'A' && c <= 'Z') ? c + 32 : c; }

// FNV-1a over prefix + a (+ ' ' + b), lower-casing token bytes on the fly.
uint64_t feature_hash(const char* prefix, std::string_view a, std::string_view b) {
  uint64_t h = kFnvOffset;
  auto mix = [&h](unsigned char c) {
    h ^= c;
    h *= kFnvPrime;
  };
  for (const char* p = prefix; *p; ++p) mix(static_cast<unsigned char>(*p));
  for (char c : a) mix(lower(static_cast<unsigned char>(c)));
  if (!b.empty()) {
    mix(' ');
    for (char c : b) mix(lower(static_cast<unsigned char>(c)));
  }
  return h;
}

}  // namespace

Status HashTextEmbedder::embed(std::string_view text, float* out) const {
  if (dim_ < 1) return Status(StatusCode::kInvalidArgument, "text embedder dimension must be >= 1");
  for (int i = 0; i < dim_; ++i) out[i] = 0.0f;
  // Counts are small integers, exact in float, so accumulation order cannot matter.
  auto add = [&](uint64_t h) { out[h % uint64_t(dim_)] += ((h >> 32) & 1) ? -1.0f : 1.0f; };
  std::string_view prev;
  size_t i = 0, tokens = 0;
  while (i < text.size()) {
    while (i < text.size() && !token_byte(static_cast<unsigned char>(text[i]))) ++i;
    size_t s = i;
    while (i < text.size() && token_byte(static_cast<unsigned char>(text[i]))) ++i;
    if (i == s) break;
    std::string_view tok = text.substr(s, i - s);
    add(feature_hash("u:", tok, {}));
    if (!prev.empty()) add(feature_hash("b:", prev, tok));
    prev = tok;
    ++tokens;
  }
  if (tokens == 0) return Status(StatusCode::kInvalidArgument, "text has no words to embed");
  double ss = 0;
  for (int k = 0; k < dim_; ++k) ss += double(out[k]) * double(out[k]);
  if (ss == 0) {  // every feature cancelled: no direction to normalise
    return Status(StatusCode::kInvalidArgument, "text embedding is all zero (features cancelled)");
  }
  const double inv = 1.0 / std::sqrt(ss);
  for (int k = 0; k < dim_; ++k) out[k] = static_cast<float>(double(out[k]) * inv);
  return Status::Ok();
}

}  // namespace osmi
