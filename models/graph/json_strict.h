// Strict JSON for the converter's untrusted inputs (the safetensors header, the model config).
// nlohmann::json on its own (a) stops at a NUL byte and ignores what follows, so "{...}\0junk"
// parses, (b) keeps the last of duplicate keys silently ({"H": 64, "H": 96} is H = 96; a tensor
// listed twice loses its first entry), and (c) skips a UTF-8 byte-order mark. Each of these
// accepts a file that means something other than it seems, and Python's json (the reference
// side, models/safetensors_io.py) refuses (a) and (c), so they are refused here too, with the
// reason in `why`. Header-only: nlohmann is header-only and this is shared by two libraries.
#pragma once
#include <cstring>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace osmi::graph {

// Parses [begin, end). Returns a discarded value and sets *why on any problem.
inline nlohmann::json parse_json_strict(const char* begin, const char* end, std::string* why) {
  using json = nlohmann::json;
  const size_t n = static_cast<size_t>(end - begin);
  if (n >= 3 && std::memcmp(begin, "\xEF\xBB\xBF", 3) == 0) {
    *why = "starts with a UTF-8 byte-order mark";
    return json(json::value_t::discarded);
  }
  if (const void* nul = std::memchr(begin, '\0', n)) {
    *why = "has a NUL byte at offset " + std::to_string(static_cast<const char*>(nul) - begin);
    return json(json::value_t::discarded);
  }
  std::vector<std::set<std::string>> open;  // keys seen so far in each enclosing object
  std::string duplicate;
  json::parser_callback_t track = [&](int, json::parse_event_t event, json& parsed) {
    if (event == json::parse_event_t::object_start) {
      open.emplace_back();
    } else if (event == json::parse_event_t::object_end) {
      if (!open.empty()) open.pop_back();
    } else if (event == json::parse_event_t::key && !open.empty() && duplicate.empty()) {
      const std::string& key = parsed.get_ref<const std::string&>();
      if (!open.back().insert(key).second) duplicate = key;
    }
    return true;
  };
  json j = json::parse(begin, end, track, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    *why = "is not valid JSON";
  } else if (!duplicate.empty()) {
    *why = "has the key '" + duplicate + "' twice in one object";
    j = json(json::value_t::discarded);
  }
  return j;
}

}  // namespace osmi::graph
