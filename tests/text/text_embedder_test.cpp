// HashTextEmbedder ("osmi-hash-v1") must equal models/text_embed.py bit for bit: the demo model is
// trained on the Python vectors and run on the C++ ones.
#include "osmi/text_embedder.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#ifndef OSMI_TEXT_GOLDEN
#error "OSMI_TEXT_GOLDEN must point at embeddings.json"
#endif

TEST(HashTextEmbedder, BitIdenticalToPython) {
  std::ifstream f(OSMI_TEXT_GOLDEN);
  ASSERT_TRUE(f) << OSMI_TEXT_GOLDEN;
  nlohmann::json j = nlohmann::json::parse(f);
  ASSERT_EQ(j["provider"], "osmi-hash-v1");
  size_t n = 0;
  for (const auto& c : j["cases"]) {
    const int dim = c["dim"];
    osmi::HashTextEmbedder e(dim);
    std::vector<float> v(dim);
    osmi::Status s = e.embed(c["text"].get<std::string>(), v.data());
    ASSERT_TRUE(s.ok()) << s.message();
    double norm = 0;
    for (int k = 0; k < dim; ++k) {
      uint32_t bits;
      std::memcpy(&bits, &v[k], 4);
      ASSERT_EQ(bits, c["bits"][k].get<uint32_t>()) << c["text"] << " dim " << dim << " k " << k;
      norm += double(v[k]) * v[k];
    }
    EXPECT_NEAR(norm, 1.0, 1e-6);
    ++n;
  }
  EXPECT_GE(n, 20u);
}

TEST(HashTextEmbedder, CaseAndPunctuationInsensitive) {
  osmi::HashTextEmbedder e(64);
  std::vector<float> a(64), b(64), c(64);
  ASSERT_TRUE(e.embed("Bring me the red cup.", a.data()).ok());
  ASSERT_TRUE(e.embed("  bring ME the RED cup!!! ", b.data()).ok());
  ASSERT_TRUE(e.embed("bring me the cup red", c.data()).ok());
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);  // bigrams make word order matter
}

TEST(HashTextEmbedder, RejectsEmptyText) {
  osmi::HashTextEmbedder e(16);
  std::vector<float> v(16);
  osmi::Status s = e.embed(" ,.;! ", v.data());
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.message(), "text has no words to embed");
}
