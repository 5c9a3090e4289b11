// osmi subcommands (spec §16). Each returns the process exit code; errors are thrown as
// std::exception with a one-line message and printed by main as "osmi <cmd>: <message>".
#pragma once
#include <string>
#include <vector>

namespace osmi::cli {

int cmd_info(const std::vector<std::string>& args);
int cmd_ot(const std::vector<std::string>& args);
int cmd_run(const std::vector<std::string>& args);
int cmd_bench(const std::vector<std::string>& args);
int cmd_eval(const std::vector<std::string>& args);

}  // namespace osmi::cli
