// `osmi run` in a build without OpenCV: image decoding is unavailable, so say so plainly. The
// library API (osmi/pipeline.h) still runs frames from memory in such a build.
#include <stdexcept>

#include "cli/commands.h"

namespace osmi::cli {

int cmd_run(const std::vector<std::string>&) {
  throw std::runtime_error("this osmi was built without OpenCV, so it cannot decode images; use a host build "
                           "or the C++ Pipeline API (osmi/pipeline.h) with frames in memory");
}

}  // namespace osmi::cli
