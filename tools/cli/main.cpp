// osmi: info | run | ot | bench | eval (spec §16). Every failure is one line on stderr and a non-zero exit.
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "cli/commands.h"

namespace {
void usage(FILE* out) {
  std::fprintf(out,
               "usage: osmi <command> [options]\n"
               "  info M.osmi [--json]\n"
               "  run --model M.osmi --image IMG.png [--seg SEG.png] (--llp H.npy | --instruction TEXT)\n"
               "      [--vci H.npy | --description TEXT] [--ova FEATS.npy | --points CLOUD.ply --camera X,Y,Z]\n"
               "      [--threads N] [--budget-ms B] [--mask OUT.png] [--overlay OUT.png] [--json] [--direct-conv]\n"
               "  ot --source S.npy --target T.npy [--reg E] [--max-iters N] [--tol T] [--json]\n"
               "  bench --model M.osmi [--iters N] [--warmup N] [--threads N] [--budget-ms B] [--rate HZ] [--json]\n"
               "        [--reference-kernels] [--pin] [--direct-conv] [--lock-memory] [--prefault] [--host-floors]\n"
               "  eval --model M.osmi --dataset DIR [--threads N] [--json] [--direct-conv]\n");
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {  // bad input like any other: one line (§16); the usage is what --help is for
    std::fprintf(stderr, "osmi: missing command (info, run, ot, bench, eval; osmi --help shows the usage)\n");
    return 2;
  }
  const std::string cmd = argv[1];
  if (cmd == "--help" || cmd == "-h" || cmd == "help") {
    usage(stdout);
    return 0;
  }
  std::vector<std::string> args(argv + 2, argv + argc);
  try {
    if (cmd == "info") return osmi::cli::cmd_info(args);
    if (cmd == "run") return osmi::cli::cmd_run(args);
    if (cmd == "ot") return osmi::cli::cmd_ot(args);
    if (cmd == "bench") return osmi::cli::cmd_bench(args);
    if (cmd == "eval") return osmi::cli::cmd_eval(args);
    std::fprintf(stderr, "osmi: unknown command '%s' (try: info, run, ot, bench, eval)\n", cmd.c_str());
    return 2;
  } catch (const std::exception& e) {
    // Messages quote user data (texts, dataset ids and paths): control characters become spaces so
    // the error stays one line.
    std::string msg = e.what();
    for (char& c : msg)
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = ' ';
    std::fprintf(stderr, "osmi %s: %s\n", cmd.c_str(), msg.c_str());
    return 1;
  }
}
