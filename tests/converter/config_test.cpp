// Config parsing (spec §15): the committed configs parse, every rule violation is a one-line error
// naming the field.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "graph/config.h"
#include "test_util.h"

namespace osmi::graph {
namespace {

using nlohmann::json;

json paper_json() {
  return json::parse(R"({"H": 480, "W": 640, "w0": 32, "blocks": [1, 2, 8, 8, 4], "neck_blocks": 2,
 "d_sbae": 2048, "h_sbae": 8, "ff_sbae": 1024, "n_crs": 2,
 "d_llp": 1536, "d_vci": 1536, "d_os": 768, "d_ova": 1536, "N_near": 10,
 "d": 256, "h": 8, "ff": 1024, "n_enc": 3, "n_dec": 3, "N_q": 10})");
}

// Parses `j` and returns the error message ("" on success).
std::string error_of(const json& j) {
  ModelConfig c;
  Status s = parse_config(j.dump(), &c);
  return s.ok() ? "" : s.message();
}

TEST(Config, CommittedConfigsParse) {
  for (const char* name : {"paper", "demo", "tiny"}) {
    ModelConfig c;
    Status s = load_config_file(testing::repo_path(std::string("models/configs/") + name + ".json"), &c);
    EXPECT_TRUE(s.ok()) << name << ": " << s.message();
  }
  ModelConfig demo = testing::load_named_config("demo");
  EXPECT_EQ(demo.H, 128);
  EXPECT_EQ(demo.c3(), 128);
  EXPECT_EQ(demo.lang_in(), 192);
  EXPECT_EQ(demo.tokens(), 16);
}

TEST(Config, OptionalFieldsTakePaperDefaults) {
  ModelConfig c;
  ASSERT_TRUE(parse_config(paper_json().dump(), &c).ok());
  EXPECT_DOUBLE_EQ(c.pixel_scale, 1.0 / 255.0);
  EXPECT_DOUBLE_EQ(c.bn_eps, 1e-5);
  EXPECT_DOUBLE_EQ(c.ln_eps, 1e-5);
  EXPECT_EQ(c.gn_groups, 32);
  EXPECT_DOUBLE_EQ(c.pml_reg, 0.01);
  EXPECT_TRUE(c.use_vci && c.use_ova && c.use_seg);
  EXPECT_EQ(c.lang_in(), 4608);
  EXPECT_EQ(c.tokens(), 300);
}

TEST(Config, RoundTripsThroughJson) {
  ModelConfig c = testing::load_named_config("demo");
  c.use_vci = false;
  c.pixel_scale = 1.0;
  ModelConfig back;
  ASSERT_TRUE(parse_config(config_to_json(c), &back).ok());
  EXPECT_EQ(config_to_json(back), config_to_json(c));
  EXPECT_FALSE(back.use_vci);
  EXPECT_DOUBLE_EQ(back.pixel_scale, 1.0);
}

TEST(Config, UnknownFieldIsNamed) {
  json j = paper_json();
  j["dropout"] = 0.1;
  EXPECT_EQ(error_of(j), "config: unknown field 'dropout'");
}

TEST(Config, MissingRequiredFieldIsNamed) {
  for (const char* field : {"H", "blocks", "d_sbae", "N_near", "N_q", "n_dec"}) {
    json j = paper_json();
    j.erase(field);
    EXPECT_EQ(error_of(j), std::string("config: missing required field '") + field + "'");
  }
}

TEST(Config, WrongTypesAreNamed) {
  json j = paper_json();
  j["H"] = 480.5;
  EXPECT_EQ(error_of(j), "config: field 'H' must be an integer");
  j = paper_json();
  j["d"] = "256";
  EXPECT_EQ(error_of(j), "config: field 'd' must be an integer");
  j = paper_json();
  j["use_seg"] = 1;
  EXPECT_EQ(error_of(j), "config: field 'use_seg' must be a boolean");
  j = paper_json();
  j["bn_eps"] = "1e-5";
  EXPECT_EQ(error_of(j), "config: field 'bn_eps' must be a number");
  j = paper_json();
  j["blocks"] = json::array({1, 2, 8, 8});
  EXPECT_EQ(error_of(j), "config: field 'blocks' must be an array of 5 integers");
  j = paper_json();
  j["blocks"][2] = 0;
  EXPECT_EQ(error_of(j), "config: field 'blocks[2]' = 0, expected > 0");
  EXPECT_EQ(error_of(json::array()), "config: top level must be a JSON object");
  ModelConfig c;
  EXPECT_EQ(parse_config("{\"H\": ", &c).message(), "config: not valid JSON");
}

// Strict JSON (graph/json_strict.h): a field given twice would otherwise be its last value, a NUL
// would end the text early and hide what follows; a huge integer is named as written.
TEST(Config, DuplicateFieldsNulBytesAndHugeIntegersAreRejected) {
  const std::string good = paper_json().dump();
  ModelConfig c;
  ASSERT_TRUE(parse_config(good, &c).ok());
  std::string dup = good;
  dup.insert(dup.size() - 1, ", \"H\": 96");
  EXPECT_EQ(parse_config(dup, &c).message(), "config: JSON has the key 'H' twice in one object");
  EXPECT_EQ(parse_config(good + std::string(1, '\0') + " trailing junk", &c).message().rfind("config: JSON has a NUL byte at offset ", 0), 0u);
  EXPECT_EQ(parse_config("\xEF\xBB\xBF" + good, &c).message(), "config: JSON starts with a UTF-8 byte-order mark");
  json j = paper_json();
  j["H"] = 18446744073709551615ull;
  EXPECT_EQ(error_of(j), "config: field 'H' = 18446744073709551615, expected <= " + std::to_string(1 << 16));
}

TEST(Config, NonPositiveValuesAreRejected) {
  json j = paper_json();
  j["n_crs"] = 0;
  EXPECT_EQ(error_of(j), "config: field 'n_crs' = 0, expected > 0");
  j = paper_json();
  j["pml_reg"] = -0.01;
  EXPECT_EQ(error_of(j), "config: field 'pml_reg' must be finite and > 0");
}

TEST(Config, DerivedWidthRules) {
  json j = paper_json();
  j["H"] = 470;
  EXPECT_EQ(error_of(j), "config: H = 470 must be a multiple of 32");
  j = paper_json();
  j["W"] = 650;
  EXPECT_EQ(error_of(j), "config: W = 650 must be a multiple of 32");
  j = paper_json();
  j["d_sbae"] = 1024;
  EXPECT_EQ(error_of(j),
            "config: d_sbae = 1024, expected 2048 (C3 = 32*w0 = 1024 x 2 visual branch(es))");
  j = paper_json();
  j["use_seg"] = false;  // one branch: d_sbae must drop to C3
  EXPECT_EQ(error_of(j),
            "config: d_sbae = 2048, expected 1024 (C3 = 32*w0 = 1024 x 1 visual branch(es))");
  j["d_sbae"] = 1024;
  EXPECT_EQ(error_of(j), "");
  j = paper_json();
  j["h_sbae"] = 3;
  EXPECT_EQ(error_of(j), "config: d_sbae = 2048 must be a multiple of h_sbae = 3");
  j = paper_json();
  j["h"] = 7;
  EXPECT_EQ(error_of(j), "config: d = 256 must be a multiple of h = 7");
  j = paper_json();
  j["gn_groups"] = 12;
  EXPECT_EQ(error_of(j), "config: d = 256 must be a multiple of gn_groups = 12");
  j = paper_json();
  j["d"] = 33;
  j["h"] = 1;
  j["gn_groups"] = 1;
  EXPECT_EQ(error_of(j),
            "config: d = 33 must be even (the 2-D sine encoding has d/2 features per axis)");
}

TEST(Config, FileErrorsNameThePath) {
  ModelConfig c;
  Status s = load_config_file("/nonexistent/c.json", &c);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("/nonexistent/c.json"), std::string::npos);
}

}  // namespace
}  // namespace osmi::graph
